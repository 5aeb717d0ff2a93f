"""Fakes of the vendor SDKs' own API surfaces (the calls our adapters make, with the
SDK's names, argument shapes and units), for tests and for rehearsing a set-up without
the hardware. Each records what the adapter asked of it; ``log_path`` (where given)
appends one line per event so a test can read what another process did."""

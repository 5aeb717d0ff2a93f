"""The haptic device kind: its stand-ins (sim, fake) and adapters, chosen by ``type:``."""

"""The intent model workflow (SPEC 3): collection recordings (:mod:`.recording`),
labels and windows as the runtime builds them (:mod:`.dataset`), grouped
cross-validation against a dwell baseline (:mod:`.evaluate`), training and model files
(:mod:`.train`), the reliability plot (:mod:`.plot`) and ``gazeguide intent``
(:mod:`.cli`)."""

"""Eye-tracker adapters (:class:`app.devices.base.GazeSource`): LSL, Tobii Pro SDK,
Pupil Labs Realtime API. Each imports its SDK only when connected."""

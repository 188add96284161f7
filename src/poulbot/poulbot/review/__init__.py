"""Reviewing a tracked recording: its frames with the tracks, the moments worth checking, and corrections of the
identities saved as the re-tracker's corrections YAML (`poulbot review RUN_FOLDER`)."""

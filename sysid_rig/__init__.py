"""System-identification rig: load cells, trial logging, observability planning and fitting."""

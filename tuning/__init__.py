"""tuning: scheduled inner-loop gain design on top of hera_sym (python-control)."""

"""lsevo's tests, one subpackage per layer of lsevo/ (and experiments/ for its scripts)."""

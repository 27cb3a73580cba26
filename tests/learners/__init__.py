"""Tests of lsevo/learners/."""

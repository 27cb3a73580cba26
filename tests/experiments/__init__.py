"""Tests of experiments/, the scripts."""

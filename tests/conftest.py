"""Puts tests/ on sys.path (pytest does so for a directory with a conftest.py), so test
directories can share tests/proc_util.py."""

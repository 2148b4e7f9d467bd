"""Experiments: scenarios, runners, plots and the ``testbench`` command line.

The only package that writes files.
"""

"""UVMS bringup: the recorder node and the `uvms` command-line tool."""

__version__ = '0.1.0'

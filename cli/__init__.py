"""The ``cameta-des`` command line (installed as ``cameta_des.cli``)."""

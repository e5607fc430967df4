"""The sub-commands of ``socialdrive``: one module each, with ``add_arguments(parser)`` and
``run(args) -> int``; each parses, calls one library function and prints (``socialdrive.cli``)."""

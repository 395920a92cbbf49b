"""The command lines behind the thin scripts in bin/: each module one command, on the parts below it."""

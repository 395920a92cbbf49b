"""The run: the parts a config names (``build``), the Trainer's loop and exact resume (``trainer``), the
loop's own state (``state``), evaluation during training (``evaluation``), where acting runs
(``devices``) and the progress bar."""

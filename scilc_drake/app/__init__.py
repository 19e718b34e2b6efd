"""The command line: scilc (cli) and scilc learn (learn, no Drake)."""

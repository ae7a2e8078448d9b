"""Active object learning by manipulation (Ude, Omrcen, Cheng 2008): the observation half."""

"""``rgbw experiment NAME``: the paper's figures and tables reproduced on simulated scenes."""

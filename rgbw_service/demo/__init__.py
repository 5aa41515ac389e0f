"""``rgbw demo`` / ``make demo``: the whole pipeline live on an in-process Zenoh session."""

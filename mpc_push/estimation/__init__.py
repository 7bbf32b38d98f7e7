"""State estimation and online identification: what a controller may know of the plant, from measurements."""

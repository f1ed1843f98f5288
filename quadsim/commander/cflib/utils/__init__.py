"""cflib.utils: the helpers lab scripts import."""

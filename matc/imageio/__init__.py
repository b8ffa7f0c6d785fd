"""Image files: encodings, attributes and writers of baked textures, tiled mip
maps, environment images and the preview's display transform.  Below the
engines and the run layer; it knows nothing of materials' graphs."""

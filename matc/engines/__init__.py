"""Engines: a material's fragment graph evaluated at many points at once (the
numpy reference, the GL compute engine, plug-ins), in bands and worker
processes.  The run layer (matc.run) calls them; they read image files through
matc.imageio and know nothing of commands, sources or outputs."""

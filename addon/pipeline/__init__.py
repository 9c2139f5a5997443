"""
The batch pipeline: ``addon/batch.py``'s steps and the render steps it runs in Blender
======================================================================================

Two halves (see README.md here):

- the batch script's own steps, loaded by ``addon/batch.py`` from beside it as
  a private package before Blender opens the .blend: :mod:`.run` (the run),
  :mod:`.args` (the options, checked as the CLI checks them), :mod:`.outputs`
  (output names, checks, the private cache), :mod:`.scene` (the scene
  prepared, the options applied), :mod:`.extension` (which Kasumi runs),
  :mod:`.interrupts` (Ctrl-C), :mod:`.common` (exit codes, the core beside the
  add-on), :mod:`.loader` (a folder loaded as a private package). They import
  only each other, the standard library and that core; the extension's modules
  they reach by name once it is enabled;
- :mod:`.render`: the render steps in Blender (a frame through the Kasumi
  group, passes rendered once and re-composited, checked writes), part of the
  extension.

Nothing is imported here: importing the package costs nothing and works in
both places.
"""

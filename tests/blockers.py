"""Test helper: Python source that makes modules unimportable in a child interpreter.

``NO_SCIPY_NO_COLOUR`` is prepended to the code a test runs with ``python -c``,
so the child behaves as Kasumi does inside Blender, where the extension
bundles neither scipy nor colour-science.
"""

NO_SCIPY_NO_COLOUR = """
import importlib.abc, sys
class _Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('scipy', 'colour'):
            raise ImportError('blocked for this test: ' + name)
sys.meta_path.insert(0, _Block())
"""

"""The verification layer: the property search, replays, the linear analysis, campaigns.

``odin_cosim.verify(...)`` is also the Python API's verification call
(:func:`odin_cosim.verify.verification.verify`): this package's module object is callable, because
a package and a function cannot otherwise share the name ``odin_cosim.verify``.
"""

import sys
import types


class _CallablePackage(types.ModuleType):
    def __call__(self, *args, **kwargs):
        from odin_cosim.verify.verification import verify

        return verify(*args, **kwargs)


sys.modules[__name__].__class__ = _CallablePackage

"""`gymnasium.make("sgmp/LiftCube-v0")` without `import sgmp_bench` first.

Gymnasium 1.x loads no entry-point plugins (0.2x did), so an installed package cannot register
its ids by metadata alone. `python -m sgmp_bench.gym_hook` (run by `make venv`) writes
`sgmp_bench_gym.pth` into the environment's site-packages; its one line runs this file, by path,
at interpreter start. This file imports nothing but `sys` and `importlib.util` and only watches for
gymnasium: when gymnasium itself is first imported, `sgmp_bench` is imported right after it,
which registers the ids. A Python that never imports gymnasium pays a `find_spec` and nothing
else; an error here never breaks gymnasium's own import.
"""

from __future__ import annotations

import importlib.util
import sys

PTH = "sgmp_bench_gym.pth"


class _AfterGymnasium:
    """A meta path finder (a `find_spec` is all one needs; importlib.abc would cost an import
    at every interpreter start) that finds gymnasium as the other finders would and wraps its
    loader to import sgmp_bench once gymnasium's module has run."""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None
        sys.meta_path.remove(self)  # once: gymnasium is imported once per interpreter
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            try:
                import sgmp_bench  # noqa: F401  (registers sgmp/<Task>-v0)
            except Exception:  # a broken checkout must not break gymnasium for everyone
                pass

        spec.loader.exec_module = exec_module
        return spec


def install_finder() -> None:
    if "gymnasium" in sys.modules:
        return  # too late to watch; `import sgmp_bench` registers the ids as always
    if not any(isinstance(f, _AfterGymnasium) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterGymnasium())


def pth_line() -> str:
    """The .pth line: run this file by path, without importing the sgmp_bench package (whose
    import would import gymnasium at every interpreter start)."""
    return (
        "import importlib.util as _u, os as _o; _s = _u.find_spec('sgmp_bench'); "
        "_h = _s and _s.origin and _u.spec_from_file_location('sgmp_bench_gym_hook', "
        "_o.path.join(_o.path.dirname(_s.origin), 'gym_hook.py')); "
        "_m = _h and _u.module_from_spec(_h); _h and _h.loader.exec_module(_m); "
        "_m and _m.install_finder()\n"
    )


def install() -> str:
    """Write the .pth into this interpreter's site-packages; returns its path."""
    import sysconfig
    from pathlib import Path

    path = Path(sysconfig.get_paths()["purelib"]) / PTH
    path.write_text(pth_line())
    return str(path)


if __name__ == "__main__":
    print(f"wrote {install()}")

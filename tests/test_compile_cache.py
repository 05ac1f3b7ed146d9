"""The compiled step's cache key (issue 18): a robot's tag hashes the code that is compiled (the template's
functions, the robot's kernels and what they use), not whole files, and numba's disk cache follows the tag."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import textwrap

import pytest
from _cli import ROOT

from vsa_envs.models.hybrid import ModelKernels
from vsa_envs.sim import compiled

_KERNELS = '''
"""A synthetic robot: its kernels and things around them."""
import math

import numpy as np

_SCALE = {scale}
_GAIN = np.array([1.0, {gain}])


def helper(x):
    """A kernel helper."""
    return {helper}


def unrelated(y):
    """{doc}"""
    return y * {unrelated}  # not used by any kernel


def kernel_f(mode, x, u, c, out):
    """{doc}"""
    # {doc}
    out[0] = x[1]
    out[1] = helper(u[0]) * _GAIN[1] - {field} * math.sin(x[0])
'''

_DEFAULTS = dict(helper="_SCALE * x", scale="2.0", gain="0.5", doc="The field.", unrelated="3", field="c[0]")


def _kernels(tmp_path, n=[0], **changes) -> ModelKernels:  # noqa: B006 - a counter: a new module each time
    n[0] += 1
    path = tmp_path / f"synthetic_kernels_{n[0]}.py"
    path.write_text(textwrap.dedent(_KERNELS.format(**{**_DEFAULTS, **changes})))
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return ModelKernels("synthetic", module.kernel_f)


def test_the_tag_ignores_docstrings_comments_and_other_functions(tmp_path):
    base = compiled._source_hash(_kernels(tmp_path))
    assert base == compiled._source_hash(_kernels(tmp_path))  # another module of the same text
    assert base == compiled._source_hash(_kernels(tmp_path, doc="Another docstring, and another comment."))
    assert base == compiled._source_hash(_kernels(tmp_path, unrelated="4"))  # a function no kernel calls


@pytest.mark.parametrize(
    "change",
    [{"field": "c[1]"}, {"helper": "x * _SCALE"}, {"scale": "2.5"}, {"gain": "0.25"}],
    ids=["kernel code", "a helper's code", "a constant it uses", "an array it uses"],
)
def test_the_tag_follows_the_kernels_code_and_what_it_uses(tmp_path, change):
    assert compiled._source_hash(_kernels(tmp_path)) != compiled._source_hash(_kernels(tmp_path, **change))


def test_the_tag_follows_the_template(monkeypatch):
    from vsa_envs.models.pendulum import VSAPendulum

    kernels = VSAPendulum.kernels
    base = compiled._source_hash(kernels)

    def _crossed(direction, g0, g1):  # the template's _crossed with another rule
        return g0 > 0.0 and g1 < 0.0

    template = tuple(_crossed if fn is compiled._crossed else fn for fn in compiled.TEMPLATE)
    monkeypatch.setattr(compiled, "TEMPLATE", template)
    compiled._template_hash.cache_clear()
    try:
        assert compiled._source_hash(kernels) != base
    finally:
        monkeypatch.undo()
        compiled._template_hash.cache_clear()
    assert compiled._source_hash(kernels) == base


def test_the_tag_is_the_same_in_another_process():
    code = ("from vsa_envs.models.brachiation import MACCEPA_BRACHIATOR_KERNELS as k; "
            "from vsa_envs.sim import compiled; print(compiled._source_hash(k))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                         check=True)  # fmt: skip
    from vsa_envs.models.brachiation import MACCEPA_BRACHIATOR_KERNELS

    assert out.stdout.strip() == compiled._source_hash(MACCEPA_BRACHIATOR_KERNELS)


@pytest.mark.skipif(not compiled.HAVE_NUMBA, reason="numba is not installed")
def test_numbas_cache_is_stamped_with_the_tag(tmp_path):
    # numba's own stamp is a hash of the file a function is in: the copies' is their tag instead
    fns = compiled.compile_kernels(_kernels(tmp_path))  # (makes the dispatchers; compiles nothing yet)
    for name in ("step_one", "env_step", "step_batch", "_rk4"):
        locator = getattr(fns, name)._cache._impl.locator
        assert type(locator).__name__ == "_TaggedLocator"
        assert locator.get_source_stamp() == fns.tag and fns.tag.startswith("synthetic_")
        assert "-tag.py" in getattr(fns, name)._cache._cache_file._index_name  # no line number in the name


@pytest.mark.skipif(not compiled.HAVE_NUMBA, reason="numba is not installed")
def test_the_tag_does_not_depend_on_what_this_process_compiled(tmp_path, monkeypatch):
    from vsa_envs.models.pendulum import VSAPendulum

    monkeypatch.setattr(compiled, "_COMPILED", {})  # nothing compiled yet
    compiled._template_hash.cache_clear()
    before = compiled._source_hash(VSAPendulum.kernels)
    compiled.compile_kernels(_kernels(tmp_path))  # (fills the module's memo of compiled robots)
    compiled._template_hash.cache_clear()
    assert compiled._source_hash(VSAPendulum.kernels) == before

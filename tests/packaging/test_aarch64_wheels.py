"""The companion computer's install resolves to binary wheels for aarch64 at every Python we claim.

The companion (a Jetson-class computer: aarch64, glibc 2.35 on JetPack 6) takes the default
dependency set of pyproject.toml. pip's own resolver answers for it here, without the hardware
(``scripts/aarch64_wheels.py``: ``pip install --dry-run --report`` with every aarch64 manylinux
``--platform`` such a machine takes, ``--python-version`` and ``--only-binary=:all:``, against the
registry as CI sees it, metadata only: torch's gigabytes are never downloaded). Each Python that
``requires-python`` admits must resolve, and the nearest one on either side must fail for want of
wheels: the bounds are the truth, not a guess. One pip process per Python, all at once (about
15 s on an idle machine, a minute on a loaded one: the registry's round trips and pip's parsing).
"""
from __future__ import annotations

import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name
from packaging.version import Version

from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[2]
wheels = load_script("aarch64_wheels")

PROJECT = wheels.project()
COMPANION = PROJECT["dependencies"]
SIM_ONLY = {"jsbsim", "mujoco"}
_NETWORK = re.compile(r"NewConnectionError|Failed to establish a new connection|Name or service not known|"
                      r"Temporary failure in name resolution|Network is unreachable|ConnectTimeout|"
                      r"Read timed out|Max retries exceeded")


def _supported() -> tuple[list[str], list[str]]:
    """The CPython 3.x versions ``requires-python`` admits, and the nearest excluded one on each side."""
    spec = SpecifierSet(PROJECT["requires-python"])
    minors = [m for m in range(6, 30) if f"3.{m}" in spec]
    assert minors and minors == list(range(minors[0], minors[-1] + 1)), spec
    return [f"3.{m}" for m in minors], [f"3.{minors[0] - 1}", f"3.{minors[-1] + 1}"]


SUPPORTED, NEIGHBOURS = _supported()


@pytest.fixture(scope="module")
def verdicts() -> dict[str, dict]:
    versions = SUPPORTED + NEIGHBOURS
    with ThreadPoolExecutor(len(versions)) as pool:
        results = dict(zip(versions, pool.map(lambda v: wheels.resolve(v, COMPANION), versions)))
    unreachable = [v for v, r in results.items() if r["rc"] and _NETWORK.search(r["out"])]
    if unreachable:
        pytest.skip(f"the package registry is unreachable from here (Python {', '.join(unreachable)}): "
                    f"{_NETWORK.search(results[unreachable[0]]['out']).group(0)}")
    return results


@pytest.mark.slow
@pytest.mark.parametrize("python", SUPPORTED)
def test_companion_set_resolves_to_aarch64_wheels(verdicts, python):
    r = verdicts[python]
    assert r["rc"] == 0, f"the companion set does not resolve for aarch64, Python {python}:\n{r['out'][-3000:]}"
    resolved = {canonicalize_name(name): wheel for name, (_, wheel) in r["install"].items()}
    for name, wheel in resolved.items():
        tags = wheel.removesuffix(".whl").split("-")[-1]     # the wheel's platform tag(s)
        assert wheel.endswith(".whl") and (tags == "any" or "aarch64" in tags), f"{name}: {wheel}"
    top = {canonicalize_name(Requirement(req).name) for req in COMPANION}
    assert top <= set(resolved), f"not resolved: {sorted(top - set(resolved))}"
    assert not SIM_ONLY & set(resolved), f"the companion set pulls {sorted(SIM_ONLY & set(resolved))}"
    # the CPU build of torch: from 2.11 the registry's aarch64 wheel is CUDA's and imports only with them
    cuda = sorted(n for n in resolved if n.startswith(("nvidia-", "cuda-")) or n == "triton")
    assert not cuda, f"the companion set pulls CUDA wheels on aarch64: {cuda}"
    assert Version(r["install"]["torch"][0]) < Version("2.11"), r["install"]["torch"]


@pytest.mark.slow
@pytest.mark.parametrize("python", NEIGHBOURS)
def test_requires_python_is_no_narrower_than_the_wheels(verdicts, python):
    """Just outside ``requires-python`` the pins have no wheels: widen it when they do."""
    r = verdicts[python]
    assert r["rc"] != 0 and "No matching distribution found" in r["out"], (
        f"the companion set resolves for aarch64 at Python {python}, outside requires-python "
        f"{PROJECT['requires-python']!r}: widen it (and the README's companion section)")


def test_sim_extra_is_the_only_place_of_jsbsim_and_mujoco():
    groups = {"dependencies": COMPANION, **{f"[{k}]": v for k, v in PROJECT["optional-dependencies"].items()}}
    places = {name: sorted(group for group, reqs in groups.items()
                           if name in {canonicalize_name(Requirement(r).name) for r in reqs})
              for name in SIM_ONLY}
    assert places == {name: ["[sim]"] for name in SIM_ONLY}, places
    # the test extra takes the sim extra through the project itself, not by naming the packages again
    assert "curiosity[sim]" in PROJECT["optional-dependencies"]["test"]


def test_torch_is_a_range_that_the_makefile_pins():
    """The companion keeps a torch it already has (a Jetson's NVIDIA build); this machine pins the CPU build;
    on aarch64 the range stops before the registry's CUDA-only wheels (2.11)."""
    torches = [Requirement(r) for r in COMPANION if canonicalize_name(Requirement(r).name) == "torch"]
    pinned = re.search(r"pip install -q torch==(\S+)", (ROOT / "Makefile").read_text())
    assert pinned, "the Makefile installs no torch==X first"
    for machine, (ok, not_ok) in {"x86_64": (pinned.group(1), "2.14"), "aarch64": ("2.10.0", "2.11.0")}.items():
        env = wheels.target_environment("3.11") | {"platform_machine": machine}
        (torch,) = [t for t in torches if wheels.applies(t, env)]
        assert not any(s.operator in ("==", "===") for s in torch.specifier), torch
        assert ok in torch.specifier and not_ok not in torch.specifier, (machine, torch)


def test_markers_are_the_targets_not_this_machines():
    """pip, on x86_64, would keep torch's x86_64-only CUDA wheels; the target's closure leaves them out
    and follows an extra's requirements only where the extra is asked for."""
    target = wheels.target_environment("3.11")
    top = wheels.for_target(["torch>=2.4,<2.14; platform_machine != 'aarch64'",
                             "torch>=2.4,<2.11; platform_machine == 'aarch64'", "mcap[lz4]==1.6.0"], target)
    assert [str(r) for r in top] == ["torch<2.11,>=2.4", "mcap[lz4]==1.6.0"]
    metadata = {"torch": {"requires_dist": ["filelock", 'nvidia-cublas-cu12==12.8; platform_system == "Linux" '
                                            'and platform_machine == "x86_64"', 'pyyaml; extra == "pyyaml"']},
                "filelock": {}, "nvidia-cublas-cu12": {}, "pyyaml": {},
                "mcap": {"requires_dist": ['lz4; extra == "lz4"', 'zstandard; python_version < "3.0"']},
                "lz4": {}, "zstandard": {}}
    assert wheels.closure(top, metadata, target) == {"torch", "filelock", "mcap", "lz4"}
    x86 = target | {"platform_machine": "x86_64"}
    assert "nvidia-cublas-cu12" in wheels.closure(top, metadata, x86)

"""A helper compiled inside one of the package's kernels is finished for linking only (no O3 pass
or machine code of its own), with the kernel's arithmetic unchanged; numba's own path stays as it
is for functions of other modules."""

from __future__ import annotations

import math

import numba
import numba.extending
import numpy as np

from firefly_vlp.localize.compiled import linking


def _kernel_of(module: str):  # type: ignore[no-untyped-def]
    """A fresh kernel calling a fresh helper that calls another, as if all three were defined in
    ``module``: float arithmetic a compiler could reorder if it were allowed to (powers, a root,
    divisions, a sum in a loop)."""

    def term(order: float, cos_psi: float, d: float, k: int) -> float:
        return (order + k) / (2.0 * math.pi) * cos_psi ** (order + 0.1 * k) / (d * d + 1e-3 * k)

    def helper(order: float, cos_psi: float, d: float) -> float:
        total = 0.0
        for k in range(5):
            total += term(order, cos_psi, d, k)
        return math.sqrt(total) + total / 3.0

    def kernel(orders: np.ndarray, cos_psi: np.ndarray, d: np.ndarray) -> np.ndarray:
        out = np.empty(orders.shape[0])
        for i in range(orders.shape[0]):
            out[i] = helper(orders[i], cos_psi[i], d[i])
        return out

    for function in (term, helper, kernel):
        function.__module__ = module
    for function in (term, helper):  # as model.jitable compiles a helper
        numba.extending.register_jitable(nogil=True, error_model="numpy", no_cfunc_wrapper=True)(function)
    return numba.njit(error_model="numpy")(kernel)


def _linked_libraries(dispatcher) -> list:  # type: ignore[no-untyped-def]
    (result,) = dispatcher.overloads.values()
    found, todo = [], list(result.library._linking_libraries)
    while todo:
        library = todo.pop()
        found.append(library)
        todo.extend(library._linking_libraries)
    return found


def test_a_helper_of_ours_is_linked_only_with_the_same_bits_as_numbas_own_path() -> None:
    assert linking.install()
    rng = np.random.default_rng(1)
    args = rng.uniform(0.5, 3.0, 64), rng.uniform(0.0, 1.0, 64), rng.uniform(0.2, 4.0, 64)
    ours, theirs = _kernel_of("firefly_vlp._linking_probe"), _kernel_of("someone_elses_code")
    mine, numbas = ours(*args), theirs(*args)
    assert mine.tobytes() == numbas.tobytes()  # bit for bit
    assert np.allclose(mine, ours.py_func(*args), rtol=1e-13)  # the plain Python's
    for kernel, linked_only in ((ours, True), (theirs, False)):
        helpers = [lib for lib in _linked_libraries(kernel) if lib.name.startswith("_kernel_of.<locals>.")]
        assert sorted({lib.name.rsplit(".", 1)[1] for lib in helpers}) == ["helper", "term"]
        assert all(lib._linked_only is linked_only for lib in helpers)
    assert not linking._pending_envs  # each helper's environment set once its kernel is in the engine


def test_asking_a_linked_only_library_for_a_function_finishes_it() -> None:
    assert linking.install()
    kernel = _kernel_of("firefly_vlp._linking_probe")
    kernel(np.ones(2), np.ones(2), np.ones(2))
    library = next(library for library in _linked_libraries(kernel) if library._linked_only)
    name = next(fn.name for fn in library._final_module.functions if not fn.is_declaration)
    assert library.get_pointer_to_function("no such function") == 0
    assert library._linked_only
    assert library.get_pointer_to_function(name) != 0
    assert not library._linked_only


def _compiles(module: str) -> list[object]:
    """The functions numba compiled (one per compile) for a kernel of ``module`` calling a helper
    (``leaf``) both directly and through another helper."""

    def leaf(v: float) -> float:
        return v * v + 1.0

    def middle(v: float) -> float:
        return leaf(v) / 2.0

    def kernel(v: float) -> float:
        return leaf(v) + middle(v)

    options = {
        "nogil": True,
        "error_model": "numpy",
        "no_cfunc_wrapper": True,
    }  # model.jitable's, model.jit's
    for function in (leaf, middle, kernel):
        function.__module__ = module
    for function in (leaf, middle):
        numba.extending.register_jitable(**options)(function)
    compiles: list[object] = []

    class Count(numba.core.event.Listener):
        def on_start(self, ev: numba.core.event.Event) -> None:
            compiles.append(ev.data["dispatcher"].py_func.__name__)

        def on_end(self, ev: numba.core.event.Event) -> None:
            pass

    with numba.core.event.install_listener("numba:compile", Count()):
        assert numba.njit(**options)(kernel)(3.0) == 10.0 + 5.0
    return compiles


def test_a_helper_called_by_a_kernel_and_by_a_helper_compiles_once() -> None:
    assert linking.install()
    assert _compiles("firefly_vlp._linking_probe") == ["kernel", "leaf", "middle"]
    assert _compiles("someone_elses_code") == ["kernel", "leaf", "middle", "leaf"]  # numba's own

"""A helper's machine code left out: the package's kernels link their helpers' IR and optimise it
once, inside each kernel.

numba turns every function it compiles into a library of its own and finishes it (optimises the
whole module at O3 and emits its machine code) as soon as it is typed and lowered, even a
function only other compiled functions call: a kernel's helper (:func:`.model.jitable`), or
numba's own implementation of ``np.empty`` or ``np.dot`` for one signature.  Such a library is
only ever linked into the libraries of its callers (its functions become ``linkonce_odr`` copies
there), which optimise it again at O3 with the rest of the kernel and emit the kernel's machine
code.  Its own O3 pass and machine code are never used (nor are its function passes needed:
its kernels' O3 pipeline simplifies each function before inlining it).

:func:`install` makes numba leave that work out for the libraries created while one of this
package's functions compiles, when the library defines no entry (neither numba's CPython wrapper
nor a C one): such a library is finished for linking only (its callees linked in, checked), and
its module is optimised and turned into machine code only if something asks it for a function's
address (then as numba does it).  Everything else (a kernel's own library, and whatever compiles
outside this package's compiles: a user's own numba code) is numba's as it is.  A kernel's machine
code then comes from the same IR through the same O3 pipeline, once instead of after a first O3
of each helper's part: the same arithmetic (no fast-math: LLVM may not reorder a floating-point
operation), checked bit for bit (``tests/localize/test_kernel_linking.py``, and every method's
estimates on the real flights against numba's own path).

A helper's environment (the pointer numba fills with the function's ``Environment``) is set once
a module that defines it is in numba's execution engine: the first kernel that links the helper.

And a helper compiled once for all its callers: numba compiles a helper (an ``overload``, what
``register_jitable`` makes) again for each set of its caller's compile flags, so a helper called
both from a kernel and from another helper (which differ in having a CPython entry only) is typed,
lowered and optimised twice, for the same arguments.  The entries a caller has do not change how
its helpers compile (numba passes a caller's error model, fast-math, runtime and inlining flags on
to its helpers, never its entries): during this package's compiles, a helper (ours, or numba's
own such as ``np.empty``'s) is compiled once per argument types and the rest of its caller's
flags.
"""

from __future__ import annotations

from typing import Any

from numba.core import codegen, event, targetconfig
from numba.core.compiler_lock import require_global_compiler_lock
from numba.core.typing import templates

#: Our functions' modules (a compile of one of them marks the libraries created meanwhile).
PACKAGE = "firefly_vlp."

#: An entry of a library from outside compiled code: numba's CPython wrapper (``cpython::`` in
#: the mangled name) or a C callback's (``cfunc.``).
ENTRY_PREFIXES = ("_ZN7cpython", "cfunc.")

#: How numba's mangled name of a compiled Python function begins.
COMPILED_PREFIX = "_ZN"

_compiling: list[bool] = []  # per compile in progress (nested): is it one of ours
_ours = 0  # how many of the compiles in progress are ours (numba compiles under one lock)
_pending_envs: dict[str, Any] = {}  # environments whose pointer no module in the engine defines yet
_installed: list[codegen.JITCPUCodegen] = []
_numbas_get_impl: Any = None  # numba's _OverloadFunctionTemplate._get_impl


class _OurCompiles(event.Listener):
    """Counts this package's compiles in progress (numba's compile events)."""

    def on_start(self, ev: event.Event) -> None:
        global _ours
        ours = getattr(ev.data["dispatcher"].py_func, "__module__", "").startswith(PACKAGE)
        _compiling.append(ours)
        _ours += ours

    def on_end(self, ev: event.Event) -> None:
        global _ours
        _ours -= _compiling.pop()


def _only_linked(module: Any) -> bool:
    """A library's own functions (before its callees are linked in) are compiled Python
    functions (numba's mangled names), none an entry: not numba's runtime library, no callback."""
    names = [fn.name for fn in module.functions if not fn.is_declaration]
    return bool(names) and all(
        n.startswith(COMPILED_PREFIX) and not n.startswith(ENTRY_PREFIXES) for n in names
    )


class LinkedLibrary(codegen.JITCodeLibrary):
    """numba's library of JIT code; one created during this package's compile that has no entry
    is finished for linking only (:mod:`this module <.linking>`): one whose own functions are all
    compiled Python functions without an entry (:func:`_only_linked`); its function passes are
    left to its kernels too."""

    def __init__(self, codegen: codegen.JITCPUCodegen, name: str) -> None:
        super().__init__(codegen, name)
        self._ours = _ours > 0
        self._linked_only = False

    def _optimize_functions(self, ll_module: Any) -> None:
        """numba's function passes over a module added to the library, except for a helper's
        own (its kernels' O3 pipeline simplifies each function before it inlines it)."""
        if self._ours and _only_linked(ll_module):
            ll_module.data_layout = self._codegen._data_layout  # as numba's
            return
        super()._optimize_functions(ll_module)

    def finalize(self) -> None:
        if not self._ours or not _only_linked(self._final_module):
            super().finalize()
            return
        require_global_compiler_lock()
        self._raise_if_finalized()
        seen = set()
        for library in self._linking_libraries:  # as numba's finalize: its callees' IR linked in
            if library not in seen:
                self._reload_init.update(library._reload_init)
                seen.add(library)
                self._final_module.link_in(library._get_module_for_linking(), preserve=True)
        self._final_module.verify()
        self._finalize_dynamic_globals()
        self._verify_declare_only_symbols()
        self._linked_only = True
        self._finalized = True

    def _finish(self) -> None:
        """The module optimised and added to the engine as numba finishes a library (for a
        library finished for linking only, when something asks for an address in it)."""
        self._linked_only = False
        self._shared_module = None  # rebuilt from the optimised module when next linked
        self._optimize_final_module()
        self._final_module.verify()
        self._dynamic_globals.clear()
        self._finalize_final_module()

    def _finalize_final_module(self) -> None:
        super()._finalize_final_module()
        _set_pending_envs(self._codegen)  # type: ignore[arg-type]

    def get_pointer_to_function(self, name: str) -> int:
        if self._linked_only:
            function = next((fn for fn in self._final_module.functions if fn.name == name), None)
            if function is None or function.is_declaration:
                return 0  # as numba's: no such symbol defined by this library
            self._finish()
        return int(super().get_pointer_to_function(name))


def _set_env(self: codegen.JITCPUCodegen, env_name: str, env: Any) -> None:
    """numba's ``set_env`` where a module in the engine defines the pointer; else kept until one does."""
    if self._engine.is_symbol_defined(env_name):
        codegen.JITCPUCodegen.set_env(self, env_name, env)
    else:
        _pending_envs[env_name] = env


def _set_pending_envs(cg: codegen.JITCPUCodegen) -> None:
    for env_name in [name for name in _pending_envs if cg._engine.is_symbol_defined(name)]:
        codegen.JITCPUCodegen.set_env(cg, env_name, _pending_envs.pop(env_name))


#: What :class:`LinkedLibrary` takes from numba's library (numba 0.6x).
_NUMBAS = (
    "finalize",
    "get_pointer_to_function",
    "_get_module_for_linking",
    "_optimize_final_module",
    "_finalize_final_module",
    "_finalize_dynamic_globals",
    "_verify_declare_only_symbols",
    "_raise_if_finalized",
)


def install() -> bool:
    """Make numba's CPU target finish this package's helpers' libraries for linking only (once
    per process); False where this numba does not have what it needs (it is then left as it is)."""
    if _installed:
        return True
    from numba.core.registry import cpu_target

    cg = cpu_target.target_context.codegen()
    if (
        type(cg) is not codegen.JITCPUCodegen
        or getattr(cg, "_library_class", None) is not codegen.JITCodeLibrary
    ):
        return False  # another target or another library already: left as it is
    if not all(hasattr(codegen.JITCodeLibrary, name) for name in _NUMBAS):
        return False
    if not all(hasattr(templates._OverloadFunctionTemplate, name) for name in ("_build_impl", "_get_impl")):
        return False
    if not hasattr(targetconfig.ConfigStack, "top_or_none"):
        return False
    global _numbas_get_impl
    _numbas_get_impl = templates._OverloadFunctionTemplate._get_impl
    templates._OverloadFunctionTemplate._get_impl = _get_impl  # type: ignore[method-assign]
    cg._library_class = LinkedLibrary
    cg.set_env = _set_env.__get__(cg)  # type: ignore[method-assign]
    event.register("numba:compile", _OurCompiles())
    _installed.append(cg)
    return True


#: The caller's flags that do not change how a helper compiles: its own entries (numba's
#: ``CPUTargetOptions.finalize`` hands its helpers ``nrt``, ``fastmath``, ``error_model`` and
#: ``forceinline``, nothing else).
_ENTRY_FLAGS = ("no_cpython_wrapper", "no_cfunc_wrapper")


def _get_impl(self: Any, args: tuple, kws: dict) -> Any:
    """numba's ``_OverloadFunctionTemplate._get_impl``: during one of this package's compiles,
    keyed on the caller's flags without its entries."""
    if not _ours:
        return _numbas_get_impl(self, args, kws)
    flags = targetconfig.ConfigStack.top_or_none()
    if flags is not None:
        flags = flags.copy()
        for name in _ENTRY_FLAGS:
            setattr(flags, name, True)
    cache_key = self.context, tuple(args), tuple(kws.items()), flags
    try:
        return self._impl_cache[cache_key]
    except KeyError:
        pass
    return self._build_impl(cache_key, args, kws)

"""Python (the numba kernels' own source) to C99, for the laws of the C export.

The sample steps of piezoloop's kernels (``_controller_step``, ``_baseline_step``) and
everything they call (``corrected_law``, ``published_law``, ``bw_jump``, ``signal_eval``,
``compensate``, ...) are translated from their ``py_func`` source by :func:`translate`,
so the exported C has no second copy of them: an edit of a kernel reaches the C at the
next export. The subset is what those
functions use, and anything else is refused (``TranslationError``) rather than guessed:

* scalars are ``real`` (``piezoloop_real``), or ``int64_t`` where every value a variable
  takes is an integer (``int(...)``, ``range`` counters, integer arithmetic), or a flag
  (comparisons, ``and``/``or``/``not``);
* an argument that is subscripted is a read-only array (``const real *``); one used inside
  a subscript, counted by ``range`` or divided by ``//`` is an integer; ``m`` and ``g`` are the law units' records
  (:class:`~piezoloop._kernels.LawModel`, :class:`~piezoloop._kernels.LawGains`), passed
  by pointer, their fields read by name or by tuple unpacking in field order;
* a function returning a tuple (nested tuples flattened) writes its values through
  pointer arguments; a caller's ``_`` receives them in dummies;
* every binary operation keeps the Python tree's grouping (``a - b - c`` is ``(a - b) -
  c``), so with contraction off the arithmetic is numba's, operation for operation;
  ``min``/``max``/``math.floor`` take numba's semantics (``pl_min``, ``pl_max``,
  ``pl_floor`` of the template);
* module constants are inlined as exact literals; comments are carried to the C.

* a step kernel's packed arrays (``cs``, ``cp``) can be bound to C structs
  (:class:`Binding`): ``cp[CP_KAPPA_1]`` reads ``p->kappa_1``, ``cp[CP_PHI + 1]`` reads
  ``p->phi[1]``, ``cs[CS_BUF + i]`` reads ``c->buf[i]``, and ``signal_eval(cp, CP_REF, t)``
  passes ``p->ref``; a field may be an integer (the sample counter), and an integer plus
  an integral constant (``k + 1.0``) stays an integer, exact in both builds where a
  float counter would stop at 2^24.
"""

import ast
import functools
import inspect
import io
import math
import textwrap
import tokenize

from ._kernels import LawGains, LawModel

STRUCTS = {"m": ("pl_law_model", LawModel._fields), "g": ("pl_law_gains", LawGains._fields)}
"""Argument names of the law units' records: (C type, fields)."""

MATH = {"sqrt": "PL_SQRT", "expm1": "PL_EXPM1", "log": "PL_LOG", "sin": "PL_SIN",
        "cos": "PL_COS", "exp": "PL_EXP", "floor": "pl_floor", "isfinite": "isfinite"}
OVERRIDES = {"NEWTON_TOL_UM": "PL_NEWTON_TOL"}
"""Module constants written as a macro of the template (the float build changes them)."""
C_WORDS = {"auto", "break", "case", "char", "const", "continue", "default", "do", "double",
           "else", "enum", "extern", "float", "for", "goto", "if", "inline", "int", "long",
           "register", "restrict", "return", "short", "signed", "sizeof", "static",
           "struct", "switch", "typedef", "union", "unsigned", "void", "volatile", "while",
           "real", "isfinite", "INFINITY", "NAN"}

REAL, INT, BOOL = "real", "int64_t", "int"
_PREC = {ast.Add: 10, ast.Sub: 10, ast.Mult: 11, ast.Div: 11, ast.FloorDiv: 11, ast.Mod: 11,
         ast.BitAnd: 6, ast.BitOr: 4}
_OPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.BitAnd: "&",
        ast.BitOr: "|", ast.Mod: "%"}
_CMP = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}


class TranslationError(Exception):
    """A construct outside the subset (the message names the function and the line)."""


def c_name(name):
    return f"pl_{name.lstrip('_')}"


def _join(a, b):
    if a is None:
        return b
    if b is None:
        return a
    if a == b:
        return a
    if REAL in (a, b):
        return REAL
    if INT in (a, b):
        return INT
    return BOOL


def _shape(node):
    """Flattened count of a returned value (nested tuples flattened)."""
    if isinstance(node, ast.Tuple):
        return tuple(_shape(e) for e in node.elts)
    return 1


def _size(shape):
    return 1 if shape == 1 else sum(_size(s) for s in shape)


def _flatten(node):
    if isinstance(node, ast.Tuple):
        return [x for e in node.elts for x in _flatten(e)]
    return [node]


class Binding:
    """An array argument of a kernel read as a C struct: slot -> field.

    ``fields`` are ``(name, first slot, slots or None for the rest, C type)``; ``ptr`` is
    the C expression of the struct pointer. A subscript ``a[BASE + offset]`` with BASE a
    module constant reads the field that starts at BASE (``ptr->name[offset]`` for an
    array field); a constant subscript reads the field holding that slot. The scalar
    fields named in ``fixed`` are read through ``fixed_ptr`` instead (the export's
    structure flags, read from its constant table so that the compiler folds them).
    """

    def __init__(self, ptr, fields, fixed=(), fixed_ptr=None):
        self.ptr = ptr
        self.fields = list(fields)
        self.fixed = frozenset(fixed)
        self.fixed_ptr = fixed_ptr
        unknown = self.fixed - {f[0] for f in self.fields if f[2] == 1}
        if unknown or (self.fixed and not fixed_ptr):
            raise ValueError(f"fixed fields {sorted(unknown)} are not scalar fields "
                             "(or no fixed_ptr)")

    def at_base(self, base):
        for name, start, n, ctype in self.fields:
            if start == base:
                return name, start, n, ctype
        return None

    def holding(self, slot):
        for name, start, n, ctype in self.fields:
            if slot == start or (n is None and slot > start) or (n and start <= slot < start + n):
                return name, start, n, ctype
        return None


STRUCT_TYPES = {"LawModel": "pl_law_model", "LawGains": "pl_law_gains"}
"""The law units' records, constructed as C compound literals."""


@functools.lru_cache(maxsize=None)
def _source(py):
    """``(source, first line, {line: [comments]})`` of a kernel's Python function.

    Kept for the process: ``inspect`` and ``tokenize`` were two thirds of an export's
    0.45 s, the same for every export of a kernel (the comments are read, never written).
    """
    lines, first_line = inspect.getsourcelines(py)
    src = textwrap.dedent("".join(lines))            # what inspect.getsource returns
    comments = {}
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            comments.setdefault(tok.start[0], []).append(tok.string[1:].strip())
    return src, first_line, comments


class Function:
    """One kernel function parsed for translation."""

    def __init__(self, func, bindings=None, public=None):
        self.bindings = dict(bindings or {})
        self.public = public            # (C name, leading C parameters) of an interface
        self.py = getattr(func, "py_func", func)
        self.name = self.py.__name__
        self.cname = c_name(self.name)
        self.globals = self.py.__globals__
        src, self.first_line, self.comments = _source(self.py)
        self.tree = ast.parse(src).body[0]
        # inlined where numba inlines it (``INLINE``'s IR inlining, ``ASSEMBLER``'s
        # forceinline): ``PL_INLINE`` of the template, always_inline under GNU C; without
        # it gcc keeps the jumps as calls, around which every live value is spilled
        # (the x86-64 ABI saves no floating-point register across a call). A kernel with
        # a loop (the feedforward's Newton, the general reference) is left to the
        # compiler: forced into a step that skips it at run time (the PI baselines), it
        # cost 6 ns of the 36 (docs/deploy.md)
        opts = getattr(func, "targetoptions", {})
        self.inline = ((opts.get("inline") == "always" or bool(opts.get("forceinline")))
                       and not any(isinstance(n, (ast.For, ast.While))
                                   for n in ast.walk(self.tree)))
        self.args = [a.arg for a in self.tree.args.args]
        if public is not None:
            self.cname = public[0]
        returns = [n for n in ast.walk(self.tree) if isinstance(n, ast.Return)]
        shapes = {_shape(r.value) for r in returns}
        if len(shapes) != 1:
            raise self.error(self.tree, f"returns of different shapes {shapes}")
        self.shape = shapes.pop()
        self.n_out = _size(self.shape) if self.shape != 1 else 0
        self._arg_kinds()

    def error(self, node, message):
        line = self.first_line + getattr(node, "lineno", 1) - 1
        return TranslationError(f"{self.name} (line {line}): {message}")

    def _arg_kinds(self):
        self.kinds = {}
        for a in self.args:
            if a in self.bindings:
                self.kinds[a] = "bound"
            elif a in STRUCTS:
                self.kinds[a] = "struct"
        for node in ast.walk(self.tree):
            if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name):
                if node.value.id in self.args:
                    self.kinds.setdefault(node.value.id, "array")
                for sub in ast.walk(node.slice):
                    if isinstance(sub, ast.Name) and sub.id in self.args:
                        self.kinds.setdefault(sub.id, "int")
            # an argument counted by range() or divided by // is an integer
            operands = []
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
                    node.func.id == "range":
                operands = node.args
            elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.FloorDiv):
                operands = [node.left, node.right]
            for sub in operands:
                if isinstance(sub, ast.Name) and sub.id in self.args:
                    self.kinds.setdefault(sub.id, "int")
        for a in self.args:
            self.kinds.setdefault(a, "real")


class Translator:
    """Translates a set of kernel functions (they may call one another)."""

    def __init__(self, funcs, steps=(), noinline=()):
        self.funcs = {}
        for f in funcs:
            fn = Function(f)
            fn.noinline = fn.name in noinline
            self.funcs[fn.name] = fn
        self.steps = [Function(f, bindings, public) for f, bindings, public in steps]

    # --- typing ------------------------------------------------------------------------

    def _expr_type(self, fn, node, env):
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool):
                return BOOL
            if isinstance(node.value, int):
                return INT
            return REAL
        if isinstance(node, ast.Name):
            if node.id in env:
                return env[node.id]
            if node.id in fn.args:
                return INT if fn.kinds[node.id] == "int" else REAL
            if node.id not in fn.globals:
                return None                 # a local not typed yet (the fixed point)
            value = fn.globals[node.id]
            if isinstance(value, bool):
                return BOOL
            if isinstance(value, int):
                return INT
            return REAL
        if isinstance(node, (ast.Compare, ast.BoolOp)):
            return BOOL
        if isinstance(node, ast.Subscript):
            ref = self._bound(fn, node, emit=False)
            return ref[1] if ref is not None else REAL
        if isinstance(node, ast.UnaryOp):
            return BOOL if isinstance(node.op, ast.Not) else self._expr_type(fn, node.operand,
                                                                              env)
        if isinstance(node, ast.BinOp):
            a, b = self._expr_type(fn, node.left, env), self._expr_type(fn, node.right, env)
            if isinstance(node.op, ast.Div):
                return REAL
            if isinstance(node.op, ast.BitAnd) and a == b == BOOL:
                return BOOL
            if self._int_constant_side(fn, node, env) is not None:
                return INT
            t = _join(a, b)
            return INT if t == BOOL else t
        if isinstance(node, ast.IfExp):
            return _join(self._expr_type(fn, node.body, env),
                         self._expr_type(fn, node.orelse, env))
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name) and f.id == "int":
                return INT
            if isinstance(f, ast.Name) and f.id in ("min", "max"):
                t = None
                for a in node.args:
                    t = _join(t, self._expr_type(fn, a, env))
                return REAL if t != INT else INT
            if isinstance(f, ast.Attribute) and f.attr == "isfinite":
                return BOOL
            if isinstance(f, ast.Name) and f.id in STRUCT_TYPES:
                return STRUCT_TYPES[f.id]
            return REAL
        return REAL

    def _local_types(self, fn):
        env = {a: ({"int": INT, "real": REAL}.get(k)) for a, k in fn.kinds.items()
               if k in ("int", "real")}
        assigned = {}

        def note(name, t):
            if name == "_" or name in fn.args:
                return
            assigned.setdefault(name, []).append(t)

        nodes = [node for node in ast.walk(fn.tree)
                 if isinstance(node, (ast.Assign, ast.AugAssign, ast.For))]
        for _ in range(8):              # to a fixed point: a variable's type uses others'
            assigned.clear()
            before = dict(env)
            for node in nodes:
                if isinstance(node, ast.Assign):
                    for target in node.targets:
                        self._note_targets(fn, target, node.value, env, note)
                elif isinstance(node, ast.AugAssign) and isinstance(node.target, ast.Name) \
                        and node.target.id not in fn.args:
                    note(node.target.id, self._expr_type(fn, node.value, env))
                    note(node.target.id, env.get(node.target.id))
                elif isinstance(node, ast.For):
                    note(node.target.id, INT)
            for name, ts in assigned.items():
                t = None
                for x in ts:
                    t = _join(t, x)
                if t is not None:
                    env[name] = t
            if env == before:           # reached: another pass notes the same types
                break
        for name in assigned:
            env.setdefault(name, REAL)
        return {k: v for k, v in env.items() if k not in fn.args}

    def _note_targets(self, fn, target, value, env, note):
        if isinstance(target, ast.Subscript):
            return
        if isinstance(target, ast.Name):
            if (isinstance(value, ast.Subscript) and isinstance(value.value, ast.Call)) or (
                    isinstance(value, ast.Call) and self._callee(value) is not None):
                note(target.id, REAL)
            else:
                note(target.id, self._expr_type(fn, value, env))
            return
        if isinstance(target, ast.Tuple):
            if isinstance(value, ast.Tuple) and len(value.elts) == len(target.elts):
                for t, v in zip(target.elts, value.elts):
                    self._note_targets(fn, t, v, env, note)
                return
            for t in target.elts:         # a call's or a record's values: reals
                if isinstance(t, ast.Name):
                    note(t.id, REAL)
            return
        raise fn.error(target, f"cannot assign to {ast.dump(target)}")

    def _const(self, fn, node):
        """The integer value of a constant index expression, or None."""
        if isinstance(node, ast.Constant) and isinstance(node.value, int) and \
                not isinstance(node.value, bool):
            return node.value
        if isinstance(node, ast.Name) and node.id not in fn.args:
            v = fn.globals.get(node.id)
            if isinstance(v, int) and not isinstance(v, bool):
                return v
            return None
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
            a, b = self._const(fn, node.left), self._const(fn, node.right)
            if a is not None and b is not None:
                return a + b if isinstance(node.op, ast.Add) else a - b
        return None

    def _terms(self, node, sign=1):
        """An index's + and - chain as [(sign, term)]."""
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
            right = 1 if isinstance(node.op, ast.Add) else -1
            return self._terms(node.left, sign) + self._terms(node.right, sign * right)
        return [(sign, node)]

    def _bound(self, fn, node, emit=True):
        """(C lvalue, C type) of a subscript of a bound array, or None (``emit=False``:
        the type only, while the locals are still being typed)."""
        if not (isinstance(node.value, ast.Name) and fn.kinds.get(node.value.id) == "bound"):
            return None
        b = fn.bindings[node.value.id]
        slot = self._const(fn, node.slice)
        if slot is not None:
            hit = b.holding(slot)
            if hit is None:
                raise fn.error(node, f"slot {slot} of {node.value.id} has no field")
            name, start, n, ctype = hit
            if n == 1:
                return f"{b.fixed_ptr if name in b.fixed else b.ptr}->{name}", ctype
            return f"{b.ptr}->{name}[{slot - start}]", ctype
        terms = self._terms(node.slice)
        for i, (sign, term) in enumerate(terms):
            base = self._const(fn, term) if isinstance(term, ast.Name) else None
            if sign == 1 and base is not None and b.at_base(base) is not None:
                name, start, n, ctype = b.at_base(base)
                rest = terms[:i] + terms[i + 1:]
                if not emit:
                    return None, ctype
                return f"{b.ptr}->{name}[{self._offset(fn, rest)}]", ctype
        raise fn.error(node, f"index {ast.unparse(node.slice)} of {node.value.id}: no field")

    def _offset(self, fn, terms):
        text = ""
        for sign, term in terms:
            t = self.expr(fn, term, self._env, 11)
            text += (t if sign == 1 else f"-{t}") if not text else (
                f" + {t}" if sign == 1 else f" - {t}")
        return text or "0"

    def _int_constant_side(self, fn, node, env):
        """For int + 1.0 or int - 1.0: the side that is an integral float constant."""
        if not isinstance(node.op, (ast.Add, ast.Sub)):
            return None
        for side, other in ((node.right, node.left), (node.left, node.right)):
            if isinstance(side, ast.Constant) and isinstance(side.value, float) and \
                    side.value.is_integer() and abs(side.value) < 2 ** 31 and \
                    self._expr_type(fn, other, env) == INT:
                return side
        return None

    def _callee(self, call):
        if isinstance(call.func, ast.Name) and call.func.id in self.funcs:
            return self.funcs[call.func.id]
        return None

    # --- expressions -------------------------------------------------------------------

    def expr(self, fn, node, env, prec=0):
        text, p = self._expr(fn, node, env)
        return f"({text})" if p < prec else text

    def _expr(self, fn, node, env):
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool):
                return ("1" if v else "0"), 20
            if isinstance(v, int):
                return str(v), 20
            if isinstance(v, float):
                return _float_literal(v), 20
            raise fn.error(node, f"constant {v!r}")
        if isinstance(node, ast.Name):
            if node.id in env or node.id in fn.args:
                return _safe(node.id), 20
            if node.id in OVERRIDES:
                return OVERRIDES[node.id], 20
            value = fn.globals.get(node.id)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise fn.error(node, f"name {node.id!r} is no local and no number constant")
            if isinstance(value, int):
                return str(value), 20
            return _float_literal(value), 20
        if isinstance(node, ast.Attribute):
            if isinstance(node.value, ast.Name) and node.value.id == "math":
                if node.attr == "inf":
                    return "PL_C(INFINITY)", 20
                if node.attr == "nan":
                    return "PL_C(NAN)", 20
                if node.attr == "pi":
                    return _float_literal(math.pi), 20
            if isinstance(node.value, ast.Name) and fn.kinds.get(node.value.id) == "struct":
                fields = STRUCTS[node.value.id][1]
                if node.attr not in fields:
                    raise fn.error(node, f"{node.value.id} has no field {node.attr}")
                return f"{node.value.id}->{node.attr}", 20
            raise fn.error(node, f"attribute {ast.unparse(node)}")
        if isinstance(node, ast.Subscript):
            ref = self._bound(fn, node)
            if ref is not None:
                return ref[0], 20
            if isinstance(node.value, ast.Name) and fn.kinds.get(node.value.id) == "array":
                return f"{node.value.id}[{self.expr(fn, node.slice, env)}]", 20
            raise fn.error(node, f"subscript {ast.unparse(node)} in an expression")
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return f"-{self.expr(fn, node.operand, env, 15)}", 14
            if isinstance(node.op, ast.Not):
                return f"!{self.expr(fn, node.operand, env, 15)}", 14
            if isinstance(node.op, ast.UAdd):
                return self._expr(fn, node.operand, env)
        if isinstance(node, ast.BinOp):
            op = type(node.op)
            if op is ast.FloorDiv:
                if not (self._expr_type(fn, node.left, env) == INT
                        and self._expr_type(fn, node.right, env) == INT):
                    raise fn.error(node, "// of reals")
                return (f"pl_floordiv({self.expr(fn, node.left, env)}, "
                        f"{self.expr(fn, node.right, env)})"), 20
            if op not in _OPS:
                raise fn.error(node, f"operator {op.__name__}")
            side = self._int_constant_side(fn, node, env)
            if side is not None:
                # an integer counter plus an integral constant stays an integer (exact in
                # both builds; float arithmetic would stop counting at 2^24)
                p = _PREC[op]
                left = (str(int(node.left.value)) if node.left is side
                        else self.expr(fn, node.left, env, p))
                right = (str(int(node.right.value)) if node.right is side
                         else self.expr(fn, node.right, env, p + 1))
                return f"{left} {_OPS[op]} {right}", p
            p = _PREC[op]
            # the tree's grouping: a right operand of the same precedence is parenthesised;
            # the operands of & and | always (C ranks them below comparisons)
            bit = op in (ast.BitAnd, ast.BitOr)
            left = self.expr(fn, node.left, env, 20 if bit else p)
            right = self.expr(fn, node.right, env, 20 if bit else p + 1)
            return f"{left} {_OPS[op]} {right}", p
        if isinstance(node, ast.Compare):
            parts = []
            left = node.left
            for op, right in zip(node.ops, node.comparators):
                if type(op) not in _CMP:
                    raise fn.error(node, f"comparison {type(op).__name__}")
                parts.append(f"{self.expr(fn, left, env, 9)} {_CMP[type(op)]} "
                             f"{self.expr(fn, right, env, 9)}")
                left = right
            if len(parts) == 1:
                return parts[0], 8
            return " && ".join(f"({x})" for x in parts), 3
        if isinstance(node, ast.BoolOp):
            op, p = ("&&", 3) if isinstance(node.op, ast.And) else ("||", 2)
            return f" {op} ".join(self.expr(fn, v, env, p + 1) for v in node.values), p
        if isinstance(node, ast.IfExp):
            return (f"{self.expr(fn, node.test, env, 2)} ? {self.expr(fn, node.body, env, 2)}"
                    f" : {self.expr(fn, node.orelse, env, 1)}"), 1
        if isinstance(node, ast.Call):
            return self._call(fn, node, env), 20
        raise fn.error(node, f"expression {ast.unparse(node)}")

    def _call(self, fn, node, env):
        f = node.func
        args = [self.expr(fn, a, env) for a in node.args]
        if node.keywords:
            raise fn.error(node, "keyword arguments")
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and \
                f.value.id == "math" and f.attr in MATH:
            return f"{MATH[f.attr]}({', '.join(args)})"
        if isinstance(f, ast.Name):
            if f.id == "abs":
                t = self._expr_type(fn, node.args[0], env)
                return f"{'llabs' if t == INT else 'PL_FABS'}({args[0]})"
            if f.id in ("min", "max") and len(args) == 2:
                return f"pl_{f.id}({args[0]}, {args[1]})"
            if f.id == "int":
                return f"(int64_t)({args[0]})"
            if f.id == "float":
                return f"(real)({args[0]})"
            if f.id in STRUCT_TYPES:
                return f"({STRUCT_TYPES[f.id]}){{{', '.join(args)}}}"
            callee = self.funcs.get(f.id)
            if callee is not None:
                if callee.n_out:
                    raise fn.error(node, f"{f.id} returns a tuple: use it in an assignment")
                return f"{callee.cname}({', '.join(self._call_args(fn, callee, node, env))})"
        raise fn.error(node, f"call of {ast.unparse(f)}")

    def _call_args(self, fn, callee, node, env):
        out = []
        zero_next = False
        for i, (name, a) in enumerate(zip(callee.args, node.args)):
            if zero_next:
                out.append("0")
                zero_next = False
            elif callee.kinds[name] == "struct":
                if isinstance(a, ast.Name) and fn.kinds.get(a.id) == "struct":
                    out.append(a.id)
                elif isinstance(a, ast.Name) and env.get(a.id) in STRUCT_TYPES.values():
                    out.append(f"&{a.id}")
                else:
                    raise fn.error(node, f"{callee.name}'s {name} must be a record")
            elif callee.kinds[name] == "array" and isinstance(a, ast.Name) and \
                    fn.kinds.get(a.id) == "bound":
                # (bound array, offset): the field that starts at the offset, from 0
                base = self._const(fn, node.args[i + 1])
                b = fn.bindings[a.id]
                hit = b.at_base(base) if base is not None else None
                if hit is None:
                    raise fn.error(node, f"{a.id} passed with an offset that starts no field")
                out.append(f"{b.ptr}->{hit[0]}")
                zero_next = True
            else:
                out.append(self.expr(fn, a, env))
        return out

    # --- statements ----------------------------------------------------------------------

    def function(self, fn):
        env = self._local_types(fn)
        self._env = env
        self._dummies = 0
        self._tmp = 0
        params = list(fn.public[1]) if fn.public else []
        for a in fn.args:
            k = fn.kinds[a]
            if k == "bound":
                continue
            if k == "array":
                params.append(f"const real *{a}")
            elif k == "struct":
                params.append(f"const {STRUCTS[a][0]} *{a}")
            elif k == "int":
                params.append(f"int64_t {a}")
            else:
                params.append(f"real {_safe(a)}")
        params += [f"real *out{i}" for i in range(fn.n_out)]
        ret = "void" if fn.n_out else "real"
        lines = []
        body = []
        for stmt in fn.tree.body:
            if isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant):
                continue                    # the docstring
            body += self.stmt(fn, stmt, env, 1)
        # a variable a callee writes through a pointer is left uninitialised: zeroing it
        # costs stores before the call that the callee's stores then replace (measured:
        # the pi step 65 ns against 47 ns); every other local starts at 0, so that no
        # path reads an indeterminate value where Python would have raised
        text = "\n".join(body)
        written = {name for name in env if f"&{_safe(name)}," in text
                   or f"&{_safe(name)})" in text}
        decls = [f"    {t} {_safe(name)} = {{0}};" if t in STRUCT_TYPES.values()
                 else f"    {t} {_safe(name)};" if name in written
                 else f"    {t} {_safe(name)} = 0;" for name, t in env.items() if name != "_"]
        if fn.public:
            decls = list(fn.public[2]) + decls + [
                f"    (void){_safe(a)};" for a in fn.args if fn.kinds[a] != "bound"]
        decls += [f"    real unused{i};" for i in range(self._dummies)]
        doc = ast.get_docstring(fn.tree) or ""
        first = doc.strip().splitlines()[0] if doc.strip() else ""
        lines.append(f"/* {fn.name} ({fn.py.__module__}): {_comment(first)} */")
        storage = ("" if fn.public else "PL_INLINE " if fn.inline else
                   "PL_NOINLINE static " if getattr(fn, "noinline", False) else "static ")
        if fn.public:
            ret = fn.public[3]
        lines.append(f"{storage}{ret} {fn.cname}({', '.join(params) or 'void'})")
        lines.append("{")
        lines += decls
        lines += body
        lines.append("}")
        return "\n".join(lines), f"{storage}{ret} {fn.cname}({', '.join(params) or 'void'});"

    def _comments(self, fn, stmt, depth):
        pad = "    " * depth
        out = []
        # comment lines directly above the statement (a block of them), and on its line
        line = stmt.lineno - 1
        block = []
        while line in fn.comments and line not in fn._used:
            block.insert(0, line)
            line -= 1
        for ln in block + ([stmt.lineno] if stmt.lineno in fn.comments else []):
            if ln in fn._used:
                continue
            fn._used.add(ln)
            for text in fn.comments[ln]:
                out.append(f"{pad}/* {_comment(text)} */")
        return out

    def stmt(self, fn, node, env, depth):
        if not hasattr(fn, "_used"):
            fn._used = set()
        pad = "    " * depth
        out = self._comments(fn, node, depth)
        if isinstance(node, ast.Assign):
            if len(node.targets) != 1:
                raise fn.error(node, "chained assignment")
            out += self._assign(fn, node.targets[0], node.value, env, pad)
        elif isinstance(node, ast.AugAssign):
            op = _OPS.get(type(node.op))
            if op is None or not isinstance(node.target, (ast.Name, ast.Subscript)):
                raise fn.error(node, "augmented assignment")
            target = self._target(fn, node.target)
            t_type = (self._bound(fn, node.target, emit=False)[1]
                      if isinstance(node.target, ast.Subscript)
                      else env.get(node.target.id))
            v = node.value
            if t_type == INT and isinstance(v, ast.Constant) and isinstance(v.value, float) \
                    and v.value.is_integer():
                value = str(int(v.value))   # a counter stays an integer
            else:
                value = self.expr(fn, v, env)
            out.append(f"{pad}{target} {op}= {value};")
        elif isinstance(node, ast.If):
            out.append(f"{pad}if ({self.expr(fn, node.test, env)}) {{")
            for s in node.body:
                out += self.stmt(fn, s, env, depth + 1)
            orelse = node.orelse
            while len(orelse) == 1 and isinstance(orelse[0], ast.If):
                e = orelse[0]
                out += self._comments(fn, e, depth)
                out.append(f"{pad}}} else if ({self.expr(fn, e.test, env)}) {{")
                for s in e.body:
                    out += self.stmt(fn, s, env, depth + 1)
                orelse = e.orelse
            if orelse:
                out.append(f"{pad}}} else {{")
                for s in orelse:
                    out += self.stmt(fn, s, env, depth + 1)
            out.append(f"{pad}}}")
        elif isinstance(node, ast.For):
            it = node.iter
            if not (isinstance(it, ast.Call) and isinstance(it.func, ast.Name)
                    and it.func.id == "range" and 1 <= len(it.args) <= 2 and not node.orelse):
                raise fn.error(node, "only for ... in range(n) or range(a, b)")
            var = node.target.id
            if var == "_":
                var = f"it{self._tmp}"
                self._tmp += 1
                env[var] = INT
            lo = "0" if len(it.args) == 1 else self.expr(fn, it.args[0], env)
            hi = self.expr(fn, it.args[-1], env)
            out.append(f"{pad}for ({var} = {lo}; {var} < {hi}; {var}++) {{")
            for s in node.body:
                out += self.stmt(fn, s, env, depth + 1)
            out.append(f"{pad}}}")
        elif isinstance(node, ast.While):
            if node.orelse:
                raise fn.error(node, "while ... else")
            out.append(f"{pad}while ({self.expr(fn, node.test, env)}) {{")
            for s in node.body:
                out += self.stmt(fn, s, env, depth + 1)
            out.append(f"{pad}}}")
        elif isinstance(node, ast.Break):
            out.append(f"{pad}break;")
        elif isinstance(node, ast.Pass):
            pass
        elif isinstance(node, ast.Return):
            if fn.n_out:
                vals = _flatten(node.value)
                for i, v in enumerate(vals):
                    out.append(f"{pad}*out{i} = {self.expr(fn, v, env)};")
                out.append(f"{pad}return;")
            else:
                out.append(f"{pad}return {self.expr(fn, node.value, env)};")
        elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            pass
        else:
            raise fn.error(node, f"statement {type(node).__name__}")
        return out

    def _target(self, fn, t):
        if isinstance(t, ast.Subscript):
            ref = self._bound(fn, t)
            if ref is None:
                raise fn.error(t, f"store into {ast.unparse(t)}")
            return ref[0]
        if isinstance(t, ast.Name):
            if t.id == "_":
                name = f"unused{self._dummies}"
                self._dummies += 1
                return name
            return _safe(t.id)
        raise fn.error(t, f"target {ast.unparse(t)}")

    def _assign(self, fn, target, value, env, pad):
        # a record unpacked in field order
        if isinstance(target, ast.Tuple) and isinstance(value, ast.Name) and \
                fn.kinds.get(value.id) == "struct":
            fields = STRUCTS[value.id][1]
            if len(fields) != len(target.elts):
                raise fn.error(target, f"{value.id} has {len(fields)} fields")
            return [f"{pad}{_safe(t.id)} = {value.id}->{f};"
                    for t, f in zip(target.elts, fields) if t.id != "_"]
        # a call of a tuple-returning function, or one value of it
        call, index = value, None
        if isinstance(value, ast.Subscript) and isinstance(value.value, ast.Call):
            call, index = value.value, value.slice
        if isinstance(call, ast.Call) and self._callee(call) is not None and \
                self._callee(call).n_out:
            callee = self._callee(call)
            args = self._call_args(fn, callee, call, env)
            if index is not None:
                if not (isinstance(index, ast.Constant) and isinstance(target, ast.Name)):
                    raise fn.error(value, "a tuple's element by a constant index")
                outs = [self._target(fn, ast.Name("_")) for _ in range(callee.n_out)]
                res = ", ".join(args + [f"&{o}" for o in outs])
                return [f"{pad}{callee.cname}({res});",
                        f"{pad}{self._target(fn, target)} = {outs[index.value]};"]
            if not isinstance(target, ast.Tuple) or callee.shape == 1:
                raise fn.error(target, f"{callee.name} returns {callee.n_out} values")
            outs = []
            for t, s in zip(target.elts, callee.shape):
                n = _size(s)
                if isinstance(t, ast.Name) and t.id == "_":
                    outs += [self._target(fn, t) for _ in range(n)]
                elif n == 1:
                    outs.append(self._target(fn, t))
                else:
                    raise fn.error(t, "a nested tuple goes to _")
            return [f"{pad}{callee.cname}({', '.join(args + [f'&{o}' for o in outs])});"]
        if isinstance(target, ast.Subscript):
            return [f"{pad}{self._target(fn, target)} = {self.expr(fn, value, env)};"]
        if isinstance(target, ast.Name):
            if target.id == "_":
                return []
            return [f"{pad}{_safe(target.id)} = {self.expr(fn, value, env)};"]
        if isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) and \
                len(target.elts) == len(value.elts):
            names = {t.id for t in target.elts if isinstance(t, ast.Name)}
            names |= {ast.unparse(t) for t in target.elts if isinstance(t, ast.Subscript)}
            used = {n.id for v in value.elts for n in ast.walk(v) if isinstance(n, ast.Name)}
            used |= {ast.unparse(n) for v in value.elts for n in ast.walk(v)
                     if isinstance(n, ast.Subscript)}
            if not names & used:            # no value reads a target: in order
                out = []
                for t, v in zip(target.elts, value.elts):
                    out += self._assign(fn, t, v, env, pad)
                return out
            tmps = []
            out = []
            for v in value.elts:
                name = f"tmp{self._tmp}"
                self._tmp += 1
                env[name] = self._expr_type(fn, v, env)
                tmps.append(name)
                out.append(f"{pad}{name} = {self.expr(fn, v, env)};")
            for t, name in zip(target.elts, tmps):
                if not (isinstance(t, ast.Name) and t.id == "_"):
                    out.append(f"{pad}{self._target(fn, t)} = {name};")
            return out
        raise fn.error(target, f"assignment {ast.unparse(target)} = {ast.unparse(value)}")

    def translate(self):
        """C text: the records' typedefs, the prototypes, then every function."""
        parts, protos = [], []
        for fn in self.funcs.values():
            text, proto = self.function(fn)
            parts.append(text)
            protos.append(proto)
        for fn in self.steps:
            parts.append(self.function(fn)[0])
        types = []
        for arg, (ctype, fields) in STRUCTS.items():
            body = " ".join(f"real {f};" for f in fields)
            types.append(f"typedef struct {{ {body} }} {ctype};")
        return "\n".join(types) + "\n\n" + "\n".join(protos) + "\n\n" + "\n\n".join(parts)


def _safe(name):
    return f"{name}_" if name in C_WORDS else name


def _comment(text):
    return text.replace("*/", "* /").replace("/*", "/ *").replace("µ", "u")


def _float_literal(v):
    """An exact C literal: Python's shortest repr reads back as the same double (and C
    compilers round decimal literals correctly)."""
    if math.isnan(v):
        return "PL_C(NAN)"
    if math.isinf(v):
        return "PL_C(INFINITY)" if v > 0 else "PL_C(-INFINITY)"
    text = repr(float(v))
    if "e" not in text and "." not in text:
        text += ".0"
    return f"PL_C({text})"


def translate(funcs, steps=(), noinline=()):
    """C99 text of ``funcs`` (numba kernels or plain functions), in the order given, then of
    ``steps``: ``(kernel, {array argument: Binding}, (C name, leading C parameters, leading
    C lines, C return type))``, public functions whose bound arrays are C structs. The
    functions named in ``noinline`` are ``PL_NOINLINE`` (GNU C's noinline): a kernel the
    step never calls for this export, kept out of its registers."""
    return Translator(funcs, steps, noinline).translate()

"""Finding runs: `--where "env=maze and (model.n_layer>=2 or tags=baseline)"` over the runs table.

A comparison is KEY OP VALUE (KEY a column, an alias or a config key as listing.resolve_key reads it;
OP one of = != < > <= >=; VALUE a number, a word or a quoted string), joined by `and` / `or` with
parentheses. The parser is a small recursive descent over a regular-expression tokenizer: no eval(),
and an error names the token and what was expected there. (pyparsing's infix_notation would be ~40
lines shorter, but reports `env=maze and` as "Expected end of text, found 'and'".)
"""

from __future__ import annotations

import re
from typing import Any

from radt.runs.listing import COLUMNS, is_column, resolve_key, row_configs
from radt.runs.rundir import RunError


class ExprError(RunError):
    """A --where expression that does not parse: names the token and what was expected there."""


OPERATORS = ("=", "!=", "<", ">", "<=", ">=")
_TOKEN = re.compile(
    r"""\s*(?:(?P<op><=|>=|!=|==|=|<|>)|(?P<paren>[()])|(?P<str>"[^"]*"|'[^']*')"""
    r"""|(?P<word>[^\s()=!<>"']+)|(?P<bad>\S))"""
)


def _tokens(expr: str) -> list[tuple[str, str, int]]:
    """[(kind, text, position)]: op, paren, str (quoted), word, bad; ends with ("end", "", len)."""
    out, pos = [], 0
    while pos < len(expr):
        m = _TOKEN.match(expr, pos)
        if m is None or m.end() == pos:  # only trailing whitespace is left
            break
        kind = m.lastgroup
        out.append((kind, m.group(kind), m.start(kind)))
        pos = m.end()
    out.append(("end", "", len(expr)))
    return out


def parse_where(expr: str):
    """`env=maze and (model.n_layer>=2 or tags=baseline)` -> a tree of ("or" | "and", [nodes]) and
    ("cmp", key, op, literal text, quoted). `and` binds tighter than `or`; no eval(), no names
    beyond keys and literals."""
    toks = _tokens(expr)
    i = 0

    def fail(tok, expected):
        kind, text, at = tok
        got = "the end of the expression" if kind == "end" else f"{text!r}"
        if kind == "bad" and text in "\"'":
            got = f"an unclosed quote {text}"
        raise ExprError(f"--where {expr!r}: {expected}, got {got} (at character {at + 1})")

    def keyword(tok, word):
        return tok[0] == "word" and tok[1].lower() == word

    def parse_chain(word, operand):
        """operand (word operand)*: `and` binds tighter than `or` by calling it from `or`'s operand."""
        nonlocal i
        parts = [operand()]
        while keyword(toks[i], word):
            i += 1
            parts.append(operand())
        return parts[0] if len(parts) == 1 else (word, parts)

    def parse_or():
        return parse_chain("or", parse_and)

    def parse_and():
        return parse_chain("and", parse_cmp)

    def parse_cmp():
        nonlocal i
        tok = toks[i]
        if tok[:2] == ("paren", "("):
            i += 1
            node = parse_or()
            if toks[i][:2] != ("paren", ")"):
                fail(toks[i], f"expected ')' to close the '(' at character {tok[2] + 1}")
            i += 1
            return node
        if tok[0] != "word" or keyword(tok, "and") or keyword(tok, "or"):
            fail(tok, "expected a key (a column such as mnc or env, or a config key such as model.n_layer)")
        key = tok[1]
        i += 1
        if toks[i][0] != "op":
            fail(toks[i], f"after {key!r} expected an operator ({', '.join(OPERATORS)})")
        op = "=" if toks[i][1] == "==" else toks[i][1]
        i += 1
        if toks[i][0] not in ("word", "str"):
            fail(toks[i], f"after {key!r} {op} expected a value (a number, a word or a quoted string)")
        lit, quoted = toks[i][1], toks[i][0] == "str"
        i += 1
        return ("cmp", key, op, lit[1:-1] if quoted else lit, quoted)

    if toks[0][0] == "end":
        fail(toks[0], "expected a comparison such as env=maze")
    node = parse_or()
    if toks[i][0] != "end":
        fail(toks[i], "expected 'and', 'or' or the end of the expression")
    return node


def _literal(text: str, quoted: bool):
    if quoted:
        return text
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _matches(value, op: str, text: str, quoted: bool, key: str, expr: str) -> bool:
    lit = _literal(text, quoted)
    if op == "!=":
        return not _matches(value, "=", text, quoted, key, expr)
    if isinstance(value, list):  # tags, record.sinks: = means "has"
        if op != "=":
            raise ExprError(f"--where {expr!r}: {key} holds a list; expected = or != (has / has not), got {op}")
        return any(_matches(v, "=", text, quoted, key, expr) for v in value)
    if op == "=":
        if lit is None or value is None:
            return lit is None and value is None
        if is_number(value) and is_number(lit):
            return float(value) == float(lit)
        if isinstance(value, bool) or isinstance(lit, bool):
            return value is lit
        return str(value) == text
    if value is None:
        return False  # a run without the value is neither above nor below anything
    if is_number(value):
        if not is_number(lit):
            raise ExprError(f"--where {expr!r}: {key} {op} {text!r}: {key} holds numbers; expected a number")
        a, b = float(value), float(lit)
    else:
        a, b = str(value), text
    return {"<": a < b, ">": a > b, "<=": a <= b, ">=": a >= b}[op]


def where(rows: list[dict[str, Any]], expr: str) -> list[dict[str, Any]]:
    """The rows matching a --where expression over their columns and flattened config keys: =, !=,
    <, >, <=, >= joined by and / or, with parentheses. A list value (tags) `=` means it holds the
    value; `a != b` is `not a = b`, so a run lacking a key matches `!=` and no ordering."""
    tree = parse_where(expr)
    keys = _cmp_keys(tree)
    flats: list[dict[str, Any]] = [{} for _ in rows]
    known: set[str] = set()
    if not all(is_column(k) for k in keys):
        flats, known = row_configs(rows)
    # every key is resolved before any row is tested, so a typo is an error, never an empty table
    resolved = {k: resolve_key(k, known, "--where key") for k in keys}

    def test(node, i) -> bool:
        if node[0] == "or":
            return any(test(n, i) for n in node[1])
        if node[0] == "and":
            return all(test(n, i) for n in node[1])
        _, key, op, text, quoted = node
        field = resolved[key]
        value = rows[i].get(field) if field in COLUMNS else flats[i].get(field)
        return _matches(value, op, text, quoted, field, expr)

    return [r for i, r in enumerate(rows) if test(tree, i)]


def _cmp_keys(node) -> list[str]:
    if node[0] == "cmp":
        return [node[1]]
    return [k for n in node[1] for k in _cmp_keys(n)]

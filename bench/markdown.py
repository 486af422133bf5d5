"""Printing for the benchmarks: lines flushed at once, and Markdown tables with aligned
columns, so the output pastes into the README as it is."""


def out(*args):
    print(*args, flush=True)


def table(headers, rows, align=None):
    """Markdown table with aligned columns (first column left, the rest right)."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    align = align or ["l"] + ["r"] * (len(headers) - 1)

    def fmt(r):
        return "| " + " | ".join(c.ljust(w) if a == "l" else c.rjust(w)
                                 for c, w, a in zip(r, widths, align)) + " |"
    sep = "|" + "|".join(("-" * (w + 1) + ":") if a == "r" else (":" + "-" * (w + 1))
                         for w, a in zip(widths, align)) + "|"
    out(fmt(cells[0]))
    out(sep)
    for r in cells[1:]:
        out(fmt(r))

"""Test helper: walking a jaxpr's equations, nested ones included."""


def equations(jaxpr):
    """Every equation of a jaxpr and of the jaxprs nested in its equations' parameters."""
    out = []
    for e in jaxpr.eqns:
        out.append(e)
        for v in e.params.values():
            for sub in (v if isinstance(v, (tuple, list)) else [v]):
                inner = getattr(sub, "jaxpr", None)
                if inner is not None and hasattr(inner, "eqns"):
                    out += equations(inner)
                elif hasattr(sub, "eqns"):
                    out += equations(sub)
    return out

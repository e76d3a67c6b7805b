"""Lists of agent ids in one-line messages, summarised when long."""

__all__ = ["agent_ids"]

#: Up to this many ids are listed one by one.
LISTED = 8


def agent_ids(ids):
    """Return ``"agent 7"``, ``"agents 3, 5"``, or for a long list ``"200 agents (0-199)"``.

    >>> agent_ids([7])
    'agent 7'
    >>> agent_ids([3, 5])
    'agents 3, 5'
    >>> agent_ids(range(200))
    '200 agents (0-199)'
    >>> agent_ids([0, 1, 2, 3, 4, 5, 6, 7, 9, 12])
    '10 agents (0, 1, 2, 3, ..., 9, 12)'
    """
    ids = sorted(int(i) for i in ids)
    if len(ids) == 1:
        return f"agent {ids[0]}"
    if len(ids) <= LISTED:
        return "agents " + ", ".join(map(str, ids))
    if ids[-1] - ids[0] == len(ids) - 1:
        return f"{len(ids)} agents ({ids[0]}-{ids[-1]})"
    head, tail = ", ".join(map(str, ids[:4])), ", ".join(map(str, ids[-2:]))
    return f"{len(ids)} agents ({head}, ..., {tail})"

"""The direct-feedthrough graph of a system and its algebraic loops.

Nodes are output signals ``(instance, output)``; an edge ``a -> b`` says that ``a`` feeds an
input that output ``b`` depends on directly (the FMUs' ``ModelStructure``). Each strongly
connected component with a cycle is an algebraic loop; :func:`tear` picks the few outputs
whose values Newton's method iterates (:mod:`orchestrator.plan`).
:func:`scattering_pairs` finds the scattering blocks that talk to each other (the system's check
and the sampled certificate use it).
"""

from __future__ import annotations


def feedthrough_graph(system) -> tuple:
    """The direct-feedthrough graph over output signals.

    Returns
    -------
    nodes : list of (instance, output)
        Every connected or recorded output, in config order.
    edges : dict
        ``{node: [successor, ...]}``: an edge ``a -> b`` when ``a`` is connected to an input
        that output ``b`` depends on directly (``ModelStructure``).
    """
    needed = [c.source for c in system.connections] + [s for s in system.record
                                                       if system.port(s).causality == "output"]
    nodes = []
    for comp in system.components.values():  # config order, then interface order
        for port in comp.interface.of("output"):
            if (comp.name, port.name) in needed:
                nodes.append((comp.name, port.name))
    sources = system.sources
    edges = {n: [] for n in nodes}
    for node in nodes:
        inst, out = node
        for inp in system.components[inst].interface.depends(out):
            src = sources.get((inst, inp))
            if src is not None and node not in edges[src]:
                edges[src].append(node)
    return nodes, edges


def strongly_connected(nodes: list, edges: dict) -> list:
    """Strongly connected components in topological order (sources first), deterministic.

    Tarjan's algorithm (iterative) finds them; Kahn's algorithm on the condensation orders
    them, ties broken by the position of each component's first node in ``nodes``.
    """
    index, low, on_stack, stack, comps = {}, {}, set(), [], []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work = [(root, 0)]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, i = work[-1]
            succ = edges[node]
            if i < len(succ):
                work[-1] = (node, i + 1)
                nxt = succ[i]
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, 0))
                elif nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    item = stack.pop()
                    on_stack.discard(item)
                    comp.append(item)
                    if item == node:
                        break
                comps.append(sorted(comp, key=nodes.index))
    owner = {n: k for k, comp in enumerate(comps) for n in comp}
    indegree = [0] * len(comps)
    succs = [set() for _ in comps]
    for node in nodes:
        for nxt in edges[node]:
            a, b = owner[node], owner[nxt]
            if a != b and b not in succs[a]:
                succs[a].add(b)
                indegree[b] += 1
    position = [nodes.index(comp[0]) for comp in comps]
    ready = sorted((k for k in range(len(comps)) if indegree[k] == 0), key=position.__getitem__)
    order = []
    while ready:
        k = ready.pop(0)
        order.append(comps[k])
        for b in succs[k]:
            indegree[b] -= 1
            if indegree[b] == 0:
                ready.append(b)
        ready.sort(key=position.__getitem__)
    return order


def is_loop(comp: list, edges: dict) -> bool:
    """True when a strongly connected component is an algebraic loop."""
    return len(comp) > 1 or comp[0] in edges[comp[0]]


def tear(comp: list, edges: dict) -> list:
    """A small set of tear outputs that leaves ``comp`` acyclic (greedy, deterministic).

    Repeatedly, in the first remaining cycle-carrying component, tear the output with most
    (in-edges x out-edges) inside it (first in order on ties), until no cycle is left.
    """
    members = set(comp)
    torn = []
    while True:
        sub = {n: ([] if n in torn else [m for m in edges[n] if m in members]) for n in comp}
        loops = [c for c in strongly_connected(comp, sub) if is_loop(c, sub)]
        if not loops:
            return torn
        group = set(loops[0])
        def score(n):
            ins = sum(1 for m in group if n in sub[m])
            outs = sum(1 for m in sub[n] if m in group)
            return ins * outs
        torn.append(max(loops[0], key=lambda n: (score(n), -comp.index(n))))


def scattering_pairs(components: dict, connections: list) -> list:
    """``(left, right)`` Components: each ScatteringLeft and a ScatteringRight it talks to
    (connected directly or through one instance, the channel)."""
    feeds = {}
    for c in connections:
        feeds.setdefault(c.source[0], set()).add(c.target[0])
    pairs = []
    for left in (c for c in components.values() if c.builtin == "ScatteringLeft"):
        reach = set(feeds.get(left.name, ()))
        for middle in list(reach):
            reach |= feeds.get(middle, set())
        pairs += [(left, components[n]) for n in sorted(reach)
                  if components[n].builtin == "ScatteringRight"]
    return pairs

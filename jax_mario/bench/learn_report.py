"""The learning benchmark's report as a table (``bin/bench.py learn`` without ``--json``)."""

from __future__ import annotations


def _first_flag_text(first: dict | None) -> str:
    if first is None:
        return "none"
    return f"{first['agent_steps']:,} / {first['episode']} / {first['wall_seconds'] / 60:.1f}"


def _when_text(at: dict | None) -> str:
    return "none" if at is None else f"{at['agent_steps']:,} / {at['minutes']:.1f} min"


def _greedy_text(greedy: dict) -> str:
    """A greedy episode's max x_pos, and 'flag' if it reached it."""
    return f"{greedy['max_x_pos']}{' flag' if greedy['flag'] else ''}"


def _percent(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}"


def print_learn(res: dict) -> None:
    """The report as a table: a row per seed, its evaluation curve and best snapshot, then the summary."""
    s = res["settings"]
    seeds = res["seeds"]
    n, eps = res["fresh_episodes"], res["eval_epsilon"]
    where = "the corridor" if s["env"] == "corridor" else f"{s['world']}-{s['stage']}"
    print(f"learn benchmark: {res['preset'] or 'LEARN_SETTINGS'}, {s['variant']} on {where}, "
          f"{res['total_steps']:,} agent steps a seed, {len(seeds)} seed(s); fresh, from the level start: "
          f"{n} episodes at epsilon {eps} and 1 greedy of the last params (and of the best snapshot), {n} random")
    print(f"  {'seed':>4} {'steps':>9} {'train min':>9}  {'first flag: steps / ep / min':<29} "
          f"{'flags start/rest.':>17} {'win %':>6} {'mean x':>7} {'best x':>7} {'greedy x':>11} "
          f"{'random x':>9} {'ratio':>6}")
    for r in seeds:
        e, g = r["eval"], r["greedy"]
        greedy = _greedy_text(g)
        ratio = f"{r['ratio']:.2f}" if r["ratio"] is not None else "-"
        print(f"  {r['seed']:>4} {r['agent_steps']:>9,} {r['train_seconds'] / 60:>9.1f}  "
              f"{_first_flag_text(r['first_flag']):<29} "
              f"{r['train_flags_from_start']:>8} / {r['train_flags_restarted']:<6} {100 * e['win_rate']:>6.0f} "
              f"{e['mean_max_x_pos']:>7.0f} {e['max_max_x_pos']:>7} {greedy:>11} "
              f"{r['random']['mean_max_x_pos']:>9.0f} {ratio:>6}")
        d, b = r["during"], r["best"]
        if d is not None:
            share = "-" if d["eval_share"] is None else f"{100 * d['eval_share']:.1f} %"
            print(f"       during training ({d['evaluations']} evaluations, {share} of the wall time): first greedy "
                  f"clear {_when_text(d['first_greedy_clear'])}; first win rate >= 50 % "
                  f"{_when_text(d['first_win_rate_50'])}; last 5: win {_percent(d['last5_win_rate'])} %, mean x "
                  f"{d['last5_mean_max_x']:.0f}")
        if b is not None:
            bg = _greedy_text(b["greedy"])
            print(f"       best snapshot (step {b['agent_steps']:,}, chosen at win {_percent(b['chosen_by']['win_rate'])} "
                  f"%): fresh win {_percent(b['eval']['win_rate'])} %, mean x {b['eval']['mean_max_x_pos']:.0f}, "
                  f"greedy {bg}")
        if r.get("sticky"):
            st = r["sticky"]
            sg = _greedy_text(st["greedy"])
            print(f"       sticky actions p={st['p']} ({st['params']}): fresh win {_percent(st['eval']['win_rate'])} %, "
                  f"mean x {st['eval']['mean_max_x_pos']:.0f}, greedy {sg}")
        if r.get("demo"):
            dm = r["demo"]
            clear = dm["first_greedy_clear_minutes_with_search"]
            print(f"       demonstration: {dm['agent_steps']} agent steps, searched in {dm['search_minutes']:.1f} min; "
                  f"first greedy clear {'none' if clear is None else f'{clear:.1f} min'} with the search")
        if r["config_changes"]:
            print(f"       note: seed {r['seed']}'s run keeps its own {r['config_changes']} from its first budget")
    ratio = f"{res['ratio']:.2f}" if res["ratio"] is not None else "-"
    shaky = "" if not res.get("sticky") else f", {_percent(res['mean_sticky_win_rate'])} % under sticky actions"
    print(f"  greedy episode of the last params reached the flag in {res['greedy_flags']} of {len(seeds)} seed(s), "
          f"during training in {res['greedy_clears_during']}; mean fresh win rate {100 * res['mean_win_rate']:.1f} % "
          f"(last params), {_percent(res['mean_best_win_rate'])} % (best snapshots) at epsilon {eps}{shaky}; mean ratio "
          f"trained / random mean max x_pos {ratio}   (runs: {', '.join(r['run_dir'] for r in seeds)})")

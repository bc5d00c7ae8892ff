"""sap.md: the plan as a Search Action Plan, in the six parts of the IAMSAR search action message.

IAMSAR Vol. II (search action message): (a) situation, (b) search area(s) with their corner points,
(c) execution: each unit's area, pattern, commence search point (CSP) and altitude, (d) co-ordination,
(e) communications, (f) reports. What the planner cannot know (the SMC and OSC, the frequencies,
the parent agencies) is left as ``____`` for the coordinator to fill.

Each unit's search area is the smallest rectangle, at any orientation, holding its route, grown by
half the track spacing each side (what its sensor sweeps), its corners in degrees and decimal
minutes as the waypoints are (:func:`tisearch.outputs.plan_export.degrees_minutes`).
"""

from __future__ import annotations

import numpy as np

from tisearch.outputs.plan_export import degrees_minutes, write_text

BLANK = "____"  # a field the coordinator fills
NM_M = 1852.0
KN_KMH = 1.852
FT_M = 0.3048


def search_areas(res, aircraft: list[dict]) -> list[dict]:
    """Each flying unit's search area: ``name``, ``unit``, ``corners`` (4, 2) lon/lat degrees, ``area_km2``,
    ``polygon`` (shapely, plane metres). Areas are lettered A, B, ... in the units' order."""
    import shapely

    plane, W = res.setup.plane, res.plan.sweep_width_m
    out = []
    for a, d in zip(res.routes, aircraft, strict=True):
        if len(a.xy) < 2:
            continue
        # the route's own smallest rectangle grown by W/2 with mitred corners: still a rectangle (a straight
        # route's is a segment, which square caps grow into one; simplify drops vertices within a metre of a side)
        rect = shapely.minimum_rotated_rectangle(shapely.LineString(a.xy)).buffer(
            0.5 * W, join_style="mitre", cap_style="square").simplify(1.0)
        xy = np.asarray(rect.exterior.coords)[:-1]
        if len(xy) != 4:
            raise ValueError(f"{d['name']}: search area with {len(xy)} corners, expected a rectangle")
        lon, lat = plane.inverse(xy[:, 0], xy[:, 1])
        name = chr(ord("A") + len(out)) if len(out) < 26 else f"A{len(out) + 1}"
        out.append({"name": name, "unit": d["name"], "corners": np.stack([lon, lat], axis=1),
                    "area_km2": rect.area / 1e6, "polygon": rect})
    return out


def _hours(t0, t1) -> float:
    return float((np.datetime64(t1, "ms") - np.datetime64(t0, "ms")) / np.timedelta64(1, "s")) / 3600.0


def _hhmm(t) -> str:
    return str(np.datetime64(t, "m"))[11:16] + "Z"


def units(res, aircraft: list[dict], transits=()) -> list[dict]:
    """What each unit is told (the SAP's execution and the briefing sheets share it).

    Keys: ``name``, ``group``, ``base`` ((lon, lat) or None), ``needed``, ``csp`` / ``end`` ((lon, lat)),
    ``on`` / ``off`` (datetime64, on station), ``on_station_h``, ``speed_kmh``, ``spacing_m``,
    ``altitude_ft`` (None: not given), ``length_km``, ``waypoints``, ``expected_pos``, ``depart`` /
    ``land`` (datetime64 or None), ``airborne_h``, ``endurance_left_h`` (None without ``[[aircraft]]``),
    ``reserve_h``, ``colour_index``.
    """
    legs = {(t["properties"]["aircraft"], t["properties"]["leg"]): t for t in transits}
    groups = {g.name: g for g in res.scenario.aircraft}
    out = []
    for i, (a, d) in enumerate(zip(res.routes, aircraft, strict=True)):
        so = res.sorties[i] if i < len(res.sorties) else None
        g = groups.get(so.group) if so is not None else None
        u = {"name": d["name"], "group": so.group if so else "", "base": so.base if so else None,
             "needed": len(d["lon"]) >= 2, "speed_kmh": a.speed_ms * 3.6, "spacing_m": res.plan.sweep_width_m,
             "altitude_ft": g.altitude_ft if g is not None else None, "waypoints": len(d["lon"]),
             "length_km": a.length_m / 1e3, "expected_pos": float(a.expected_pos) if len(d["lon"]) else 0.0,
             "depart": None, "land": None, "airborne_h": None, "endurance_left_h": None,
             "reserve_h": so.reserve_s / 3600 if so else None, "colour_index": i,
             "csp": None, "end": None, "on": None, "off": None, "on_station_h": 0.0}
        if u["needed"]:
            u.update(csp=(float(d["lon"][0]), float(d["lat"][0])), end=(float(d["lon"][-1]), float(d["lat"][-1])),
                     on=d["time"][0], off=d["time"][-1], on_station_h=_hours(d["time"][0], d["time"][-1]))
            o, b = legs.get((d["name"], "out")), legs.get((d["name"], "back"))
            if o is not None and b is not None:
                u.update(depart=o["time"][0], land=b["time"][-1], airborne_h=_hours(o["time"][0], b["time"][-1]))
        if so is not None:
            u["endurance_left_h"] = (so.endurance_s - so.reserve_s) / 3600 - (u["airborne_h"] or 0.0)
        out.append(u)
    return out


def _situation(res) -> list[str]:
    sc, setup = res.scenario, res.setup
    lines = ["## (a) Situation", "", f"Incident: {sc.name}: {sc.description}".rstrip(": "), ""]
    if sc.hypotheses:
        lines += ["Where and when the object went into the water (the mixture prior, `[[hypotheses]]`):", "",
                  "| hypothesis | kind | weight | distress time (UTC) | object |", "|---|---|---|---|---|"]
        for h in sc.hypotheses:
            t0 = h.time_start if h.time_start is not None else sc.splash.time
            t1 = h.time_end if h.time_end is not None else t0
            t0, t1 = np.datetime64(t0, "s"), np.datetime64(t1, "s")
            when = f"{t0}Z" if t1 == t0 else f"{t0}Z .. {t1}Z"
            lines.append(f"| {h.label or h.kind} | {h.kind} | {h.weight:g} | {when} | {h.object or 'as [targets]'} |")
        lines.append("")
    else:
        c = setup.splash.centroid
        lon, lat = setup.plane.inverse(c.x, c.y)
        lines += [f"Last known area (the splash polygon): centre {degrees_minutes(lon, lat)}, "
                  f"{setup.splash.area / 1e6:,.0f} km2, at {np.datetime64(sc.splash.time, 's')}Z.", ""]
    tg = sc.targets
    obj = (f"leeway class {tg.leeway_class}" if tg.leeway_class else
           f"windage {tg.windage:g} of the 10 m wind" if tg.windage is not None else "drifting with the current only")
    classes = sorted({g.object_class for g in sc.aircraft if g.object_class})
    lines += [f"Search object: {obj}" + (f"; sweep widths for {', '.join(classes)} (IAMSAR visual table)"
                                         if classes else "") + ".", ""]
    g = res.setup.grid
    m = res.prior * g.cell_area
    xx, yy = np.meshgrid(g.x, g.y)
    mass = float(m.sum())
    lon, lat = setup.plane.inverse(float((m * xx).sum() / mass), float((m * yy).sum() / mass)) if mass > 0 else (0, 0)
    since = float((res.window_start - np.datetime64(sc.splash.time, "s")) / np.timedelta64(1, "s")) / 3600
    w = res.window
    end = res.t_splash + np.timedelta64(int(round(w.end_s)), "s")
    lines += [f"Search window: {res.window_start}Z .. {end}Z ({w.duration_s / 3600:.2f} h), "
              f"{since:.1f} h after the incident time.",
              f"Datum at the window's start (the drifted probability's centre of mass): {degrees_minutes(lon, lat)}; "
              f"probability inside the planned domain {mass:.4f}.",
              f"Weather: {BLANK} (forecast and its period). SAR facilities on scene: {BLANK}.", ""]
    return lines


def _areas(areas: list[dict]) -> list[str]:
    lines = ["## (b) Search areas", "",
             "| area | unit | size (km2) | size (NM2) | corner points |", "|---|---|---|---|---|"]
    for a in areas:
        corners = " / ".join(degrees_minutes(lo, la) for lo, la in a["corners"])
        lines.append(f"| {a['name']} | {a['unit']} | {a['area_km2']:.0f} | {a['area_km2'] * 1e6 / NM_M**2:.0f} | "
                     f"{corners} |")
    return lines + ["", "Each area: the smallest rectangle holding its unit's route, grown by half the track "
                    "spacing each side; the route's own waypoints are in plan.gpx and waypoints.csv.", ""]


def _execution(res, us: list[dict], areas: list[dict]) -> list[str]:
    method = res.plan.info.get("method", "planner")
    by_unit = {a["unit"]: a["name"] for a in areas}
    lines = ["## (c) Execution", "",
             f"Pattern: the planner's {method} route, tracks laid in the drifting frame (each waypoint where its "
             "water is when the unit passes): fly the waypoints in order at their times.", "",
             "| unit | group | parent agency | area | CSP | on station (UTC) | track spacing (m, NM) | "
             "search speed (km/h, kn) | altitude (ft) | time on station (h) | waypoints | expected POS |",
             "|---" * 12 + "|"]
    for u in us:
        if not u["needed"]:
            lines.append(f"| {u['name']} | {u['group']} | {BLANK} | not needed | | | | | | 0.00 | 0 | 0 |")
            continue
        alt = f"{u['altitude_ft']:.0f}" if u["altitude_ft"] is not None else BLANK
        lines.append(f"| {u['name']} | {u['group']} | {BLANK} | {by_unit.get(u['name'], '')} | "
                     f"{degrees_minutes(*u['csp'])} | {_hhmm(u['on'])}..{_hhmm(u['off'])} | "
                     f"{u['spacing_m']:.0f}, {u['spacing_m'] / NM_M:.2f} | {u['speed_kmh']:.0f}, "
                     f"{u['speed_kmh'] / KN_KMH:.0f} | {alt} | {u['on_station_h']:.2f} | {u['waypoints']} | "
                     f"{u['expected_pos']:.4f} |")
    return lines + ["", "Sweep width = track spacing (coverage factor 1 on each unit's own tracks).", ""]


def _coordination(res, us: list[dict]) -> list[str]:
    lines = ["## (d) Co-ordination", "", f"SMC: {BLANK}", f"OSC: {BLANK}", f"Aircraft co-ordinator (ACO): {BLANK}", "",
             "| unit | base (lon, lat) | departs (UTC) | on scene (UTC) | off scene (UTC) | lands (UTC) | "
             "airborne (h) | reserve (h) | endurance left (h) |", "|---" * 9 + "|"]
    for u in us:
        if not u["needed"]:
            continue
        base = f"{u['base'][0]:.3f}, {u['base'][1]:.3f}" if u["base"] else "on station the whole window"
        def opt(v, f):
            return f(v) if v is not None else ""
        lines.append(f"| {u['name']} | {base} | {opt(u['depart'], _hhmm)} | {_hhmm(u['on'])} | {_hhmm(u['off'])} | "
                     f"{opt(u['land'], _hhmm)} | {opt(u['airborne_h'], lambda v: f'{v:.2f}')} | "
                     f"{opt(u['reserve_h'], lambda v: f'{v:.2f}')} | "
                     f"{opt(u['endurance_left_h'], lambda v: f'{v:+.2f}')} |")
    return lines + ["", f"Track spacing {res.plan.sweep_width_m:.0f} m, coverage factor 1 desired on each unit's "
                    f"tracks; the routes together expect POS {res.route_pos:.4f}.",
                    f"Airspace reservation: {BLANK}. Sea exclusion zones: {BLANK}. Separation between units: "
                    f"{BLANK} (the areas may overlap: routes laid in the drifting frame interleave).", ""]


def _communications() -> list[str]:
    return ["## (e) Communications", "",
            f"Control channels: primary {BLANK}, secondary {BLANK}.", f"On-scene channels: {BLANK}.",
            f"Monitor channels: {BLANK} (121.5 MHz and 243 MHz for beacons where fitted).",
            f"Press channel: {BLANK}. Identification of units: {BLANK}.", ""]


def _reports() -> list[str]:
    return ["## (f) Reports", "",
            "On arrival on scene: the on-scene weather to the OSC. Hourly: position and progress (area covered) to "
            f"the OSC; the OSC's SITREPs to the SMC at {BLANK}.",
            "At the end of the search: each unit's track actually flown (GPX or CSV): it is the negative information "
            "the next window's plan starts from (`tisearch plan --searched FILE`), with the areas searched, "
            "the track spacing flown and any sightings.", ""]


def sap_text(res, aircraft: list[dict], transits=(), command: str = "") -> str:
    """The Search Action Plan (markdown) of a plan (``tisearch.jobs.plan.PlanResult``) and its routes."""
    us = units(res, aircraft, transits)
    areas = search_areas(res, aircraft)
    head = [f"# Search Action Plan: {res.scenario.name}, {res.window_start}Z", "",
            f"From: {BLANK} (SMC). To: the units below, the OSC. Information: {BLANK}.",
            f"Produced by `{command}`." if command else "Produced by tisearch plan.", ""]
    lines = head + _situation(res) + _areas(areas) + _execution(res, us, areas) + _coordination(res, us)
    return "\n".join(lines + _communications() + _reports())


def write_sap(path, res, aircraft: list[dict], transits=(), command: str = "") -> None:
    """Write :func:`sap_text` to ``path`` (whole or not at all)."""
    write_text(path, sap_text(res, aircraft, transits, command))

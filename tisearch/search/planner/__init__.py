"""The search planner: per-aircraft timed tracks over the drifting density.

Pure functions: density (or posterior) on a grid + a flow map + a fleet -> one timed path per
aircraft. Coordinates are search-plane metres (equal-area), times seconds since the window start.

The bound a day's effort can reach is the probability mass in the densest region whose area is
the effort Z = sum_i v_i D_i W (`effort_bound`). A plan reaches it when every metre flown sweeps a
fresh band of width W over the densest ground, at the time the targets are there. So:

- **Drifting frame** (`flowmap`). Targets drift; the density at the window start p(x, t0), read in
  the labels x of the flow map X(t; x), is the density of where each target *will* be. The planner
  lays its tracks in that label frame and flies each vertex, planned for time t, at X(t; x)
  (`drift_path`), so a track lands on its targets when the aircraft passes, not where they were.
- **Rings** (`rings`, `ring_route`). Closed tracks W apart along the shape of the densest region,
  chained by cheapest insertion and shared among the aircraft.
- **Strips, not cells** (`strips`). The label plane is cut into strips one sweep width W wide along
  the track direction; each strip's mass per metre of track decides which stretches are flown (a
  threshold lambda, bisected until the fleet's flight is used), so no track sweeps half-empty ground.
  Flown stretches are grouped into monotone cells, each swept in snake order; cells are chained
  nearest-first and the chain is cut into one piece per aircraft in proportion to its flight length.
- **Turns** (`dubins`). Between stretches an aircraft flies a Dubins path (minimum turn radius R)
  rather than a corner; its length is charged to the flight.
- **Posterior** (`posterior`). The caller passes p exp(-c), c the exposure of the tracks already flown by the
  detection model, carried by the currents to the window start (`searched_survival`).
- **Judged** (`detection`) by the detection model's expected probability of success.
- **Flyable** (`endurance`, `route`). A sortie ends where the flight home still fits the endurance
  less the reserve; the exported route keeps at most a set number of waypoints, chosen on the label
  path and fitted to the drifted one, and is judged as flown.

The modules: `plan` (the result types), `window` (`plan_search`), `density`, `paths`, `dubins`,
`strips`, `rings`, `ring_route`, `flowmap`, `detection`, `posterior`, `endurance`, `route`.
"""

from __future__ import annotations

from tisearch.search.planner.density import effort_area_m2, effort_bound
from tisearch.search.planner.detection import band_mass, expected_pos, fleet_exposures, fleet_pos, tracer_samples
from tisearch.search.planner.dubins import dubins_length, dubins_path, turn_radius_m
from tisearch.search.planner.endurance import (
                                              airborne_s,
                                              fit_endurance,
                                              fit_path,
                                              overrun_estimate_s,
                                              overrun_s,
                                              transit_fn,
)
from tisearch.search.planner.flowmap import drift_path, drift_paths, flow_map_from_drifter
from tisearch.search.planner.plan import AircraftPlan, Plan, PlannerInputError
from tisearch.search.planner.posterior import carried_survival, carry_on, carry_tracks, searched_survival
from tisearch.search.planner.route import (
    route_swept_mass,
    simplify_fleet,
    simplify_indices,
    simplify_plan,
    waypoint_indices,
)
from tisearch.search.planner.window import plan_search

__all__ = [
    "PlannerInputError",
    "AircraftPlan",
    "Plan",
    "turn_radius_m",
    "effort_area_m2",
    "effort_bound",
    "dubins_length",
    "dubins_path",
    "plan_search",
    "drift_path",
    "drift_paths",
    "flow_map_from_drifter",
    "expected_pos",
    "fleet_exposures",
    "fleet_pos",
    "tracer_samples",
    "band_mass",
    "searched_survival",
    "carry_tracks",
    "carry_on",
    "carried_survival",
    "airborne_s",
    "fit_endurance",
    "fit_path",
    "overrun_estimate_s",
    "overrun_s",
    "transit_fn",
    "simplify_indices",
    "simplify_plan",
    "simplify_fleet",
    "waypoint_indices",
    "route_swept_mass",
]

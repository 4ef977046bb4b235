"""The planner agent at dispatch (DESIGN.md, "Dispatch and the planner agent"): candidate
routes (:mod:`.candidates`), the fleet's ETAs under each, read from the state database
(:mod:`.statedb`), the deadline-aware choice (:mod:`.selection`), and the planners a scenario
can name (:mod:`.agent`)."""

# The study run by `snakemake --cores 2` from the repository root (docs/studies.md): how
# mission duration and robustness change with the fleet size and the drone separation
# Γ_dis on the NREL-5MW inspection mission, and how every plan flies under two wind
# levels. Checked and expanded by workflow/scripts/study_config.py; relative paths are
# relative to the repository root. A --configfile or --config is merged on top of this
# file (mappings key by key, everything else replaced: a mission set to null is left out,
# flights: null turns the flights off).
stlmission: stlmission          # the CLI (the installed one on PATH), or a path to it
python: null                    # interpreter of the helper scripts (null: Snakemake's own)
out: out/study

missions:
  nrel5mw:
    base: missions/nrel5mw_3uav.yaml
    # Homes on y = -45 m, z = 2 m, 25 m apart in every case, so only N and Γ_dis change.
    home_spacing_m: 25
    home_y_m: -45
    home_z_m: 2
    workspace_margin_m: 20

fleets: [1, 2, 3, 4, 6]         # drones per case (airframes cycle over the base fleet's)
separations_m: [3, 5, 8, 12]    # Γ_dis, safety.separation_m
horizons_s: [600]               # T_N: the base mission's 300 s is too short for one drone
margins_m: null                 # ζ, robustness_threshold (null: the base mission's), e.g. [0.1, 0.3]
standoffs_m: null               # tasks' standoff_m (null: the base mission's), e.g. [6, 8, 10]
scan_speeds_mps: null           # blade scans' max_scan_speed_mps (null: the base mission's)

options:                        # extra CLI options per stage; a change re-runs that stage on
  allocate: []                  # e.g. [--objective, total] or [--time-limit, "30"]
  refine: []                    # e.g. [--max-iterations, "500"]
  report: []                    # e.g. [--rate-hz, "200"]
  simulate: []                  # e.g. [--no-replan]
  margin: []                    # e.g. [--controller, se3]

flights:                        # every plan flown by `stlmission simulate`: winds x seeds
  winds:                        # wind acceleration disturbance, m/s^2 (simulate's `wind`)
    light: {gust_std_mps2: [0.1, 0.1, 0.05]}
    strong: {mean_mps2: [0.3, 0.0, 0.0], gust_std_mps2: [0.2, 0.2, 0.1]}
    # gale: {mean_mps2: [1.0, 0.0, 0.0], gust_std_mps2: [0.6, 0.6, 0.3]}  # replans: ~4 min a flight
  seeds: [1, 2]

margin: null                    # the margin study of every plan on rotorpy (stlmission margin):
                                # e.g. {vehicle: inspection, wind: "dryden:8,1.5", flights: 59}

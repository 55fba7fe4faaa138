# The study run by `snakemake -s scripts/study/Snakefile --cores 2` (see README.md here):
# how mission duration and robustness change with the fleet size and the drone
# separation Γ_dis on the NREL-5MW inspection mission, and how every plan flies under two
# wind levels. Checked and expanded by study_config.py; relative paths are relative to
# the repository root. A --configfile that declares `missions` replaces this file.
stlmission: stlmission          # the CLI (the installed one on PATH), or a path to it
python: null                    # interpreter of the helper scripts (null: Snakemake's own)
out: scripts/study/out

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

options:                        # extra CLI options per stage; a change re-runs that stage on
  allocate: []                  # e.g. [--objective, total] or [--time-limit, "30"]
  refine: []                    # e.g. [--max-iterations, "500"]
  report: []                    # e.g. [--rate-hz, "200"]
  simulate: []                  # e.g. [--no-replan]

flights:                        # every plan flown by `stlmission simulate`: winds x seeds
  winds:                        # wind acceleration disturbance, m/s^2 (simulate's `wind`)
    light: {gust_std_mps2: [0.1, 0.1, 0.05]}
    strong: {mean_mps2: [0.3, 0.0, 0.0], gust_std_mps2: [0.2, 0.2, 0.1]}
    # gale: {mean_mps2: [1.0, 0.0, 0.0], gust_std_mps2: [0.6, 0.6, 0.3]}  # replans: ~4 min a flight
  seeds: [1, 2]

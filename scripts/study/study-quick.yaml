# A small version of study.yaml (2 fleet sizes x 2 separations, one wind, one seed):
#   snakemake -s scripts/study/Snakefile --cores 2 --configfile scripts/study/study-quick.yaml
out: scripts/study/out-quick
missions:
  nrel5mw:
    base: missions/nrel5mw_3uav.yaml
    home_spacing_m: 25
    home_y_m: -45
    home_z_m: 2
    workspace_margin_m: 20
fleets: [2, 3]
separations_m: [5, 12]
horizons_s: [600]
flights:
  winds:
    light: {gust_std_mps2: [0.1, 0.1, 0.05]}
  seeds: [1]

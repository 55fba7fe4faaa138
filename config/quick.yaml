# A small version of config/config.yaml (2 fleet sizes x 2 separations, one wind, one
# seed), merged on top of it:
#   snakemake --cores 2 --configfile config/quick.yaml
out: out/study-quick
fleets: [2, 3]
separations_m: [5, 12]
flights:
  winds:
    strong: null
  seeds: [1]

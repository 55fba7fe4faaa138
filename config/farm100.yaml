# A 100-turbine farm's day (missions/farms/nrel5mw_farm100.yaml, written by
# workflow/scripts/make_farm.py --turbines 100), merged on top of config/config.yaml:
#   snakemake farms --configfile config/farm100.yaml --profile workflow/profiles/slurm
farms:
  nrel5mw_farm100: missions/farms/nrel5mw_farm100.yaml

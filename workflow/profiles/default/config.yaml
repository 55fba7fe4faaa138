# Snakemake reads this workflow profile by itself (profiles/default next to the Snakefile)
# on every run of workflow/Snakefile, local or with --profile workflow/profiles/slurm.
keep-going: true          # a job that fails (CLI exit 1 or 2) stops only what depends on it
rerun-incomplete: true    # a job killed half-way is redone, not trusted
printshellcmds: false

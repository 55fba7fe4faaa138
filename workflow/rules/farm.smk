# Wind farms planned sortie by sortie (docs/farm.md, "On a cluster"): for every farm of the
# config's `farms`, in FARM_OUT/<farm>/ the same artefacts as `stlmission farm`, each
# step a job:
#
#   farm_schedule (checkpoint)  level 1 on every turbine and the day's schedule:
#                               farm_schedule.json, the sorties (threads: farm_threads)
#   farm_sortie                 one job per sortie: sorties/<name>/{targets,allocation,
#                               plan,report}.json (exit 4, not within margin, is a result)
#   farm_assemble               the farm plan: farm_plan.json and the figures
#   farm_validate               stlmission validate of the farm, schedule and farm plan
#                               (every sortie's artefacts re-checked): validate.xml
#
# The sorties are known only once farm_schedule has run (how many a turbine needs comes
# out of its split, and a sortie's mission depends on its drone and slot), so it is a
# checkpoint: a dry run before it lists the schedule, assemble and validate jobs; after
# it, every sortie job with its resources.


wildcard_constraints:
    farm=r"[A-Za-z0-9][A-Za-z0-9_-]*",
    sortie=r"[A-Za-z0-9][A-Za-z0-9_-]*_s\d+",


checkpoint farm_schedule:
    conda:
        ENV
    input:
        farm=lambda wc: str(STUDY.farms[wc.farm]),
    output:
        f"{FARM}/farm_schedule.json",
    log:
        f"{FARM}/logs/farm_schedule.log",
    params:
        cli=CLI,
        out=lambda wc, output: str(Path(output[0]).parent),
    threads: lambda wc: farm_threads(wc.farm)
    resources:
        mem_mb=lambda wc, threads, attempt: farm_memory_mb(threads)
        * attempt,
        runtime=lambda wc, threads, attempt: farm_minutes("schedule", wc.farm, threads)
        * attempt,
    shell:
        "export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1;"
        " {params.cli} -q farm {input.farm:q} -o {params.out:q} --schedule-only"
        " --jobs {threads} 2> {log:q}"


rule farm_sortie:
    conda:
        ENV
    input:
        farm=lambda wc: str(STUDY.farms[wc.farm]),
        schedule=f"{FARM}/farm_schedule.json",
    output:
        multiext(
            f"{FARM}/sorties/{{sortie}}/",
            "targets.json",
            "allocation.json",
            "plan.json",
            "report.json",
        ),
    log:
        f"{FARM}/logs/{{sortie}}.log",
    params:
        cli=CLI,
        out=lambda wc, input: str(Path(input.schedule).parent),
    threads: 1
    resources:
        mem_mb=lambda wc, attempt: sortie_memory_mb(wc.farm, wc.sortie) * attempt,
        runtime=lambda wc, attempt: sortie_minutes(wc.farm, wc.sortie) * attempt,
    shell:
        "export OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads} MKL_NUM_THREADS={threads};"
        " {params.cli} -q farm {input.farm:q} -o {params.out:q} --sortie {wildcards.sortie}"
        " 2> {log:q} || test $? -eq 4"


rule farm_assemble:
    conda:
        ENV
    input:
        farm=lambda wc: str(STUDY.farms[wc.farm]),
        schedule=f"{FARM}/farm_schedule.json",
        reports=lambda wc: sortie_files(wc, "report.json"),
    output:
        plan=f"{FARM}/farm_plan.json",
        gantt=f"{FARM}/figures/gantt.png",
        map=f"{FARM}/figures/map.png",
    log:
        f"{FARM}/logs/farm_assemble.log",
    params:
        cli=CLI,
        out=lambda wc, input: str(Path(input.schedule).parent),
    threads: lambda wc: farm_threads(wc.farm)
    resources:
        mem_mb=lambda wc, threads, attempt: farm_memory_mb(threads)
        * attempt,
        runtime=lambda wc, threads, attempt: farm_minutes("assemble", wc.farm, threads)
        * attempt,
    shell:
        "export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1;"
        " {params.cli} -q farm {input.farm:q} -o {params.out:q} --assemble --jobs {threads}"
        " 2> {log:q} || test $? -eq 4"


rule farm_validate:
    conda:
        ENV
    input:
        farm=lambda wc: str(STUDY.farms[wc.farm]),
        schedule=f"{FARM}/farm_schedule.json",
        plan=f"{FARM}/farm_plan.json",
    output:
        f"{FARM}/validate.xml",
    log:
        f"{FARM}/logs/farm_validate.log",
    params:
        cli=CLI,
    threads: 1
    resources:
        mem_mb=lambda wc, attempt: farm_memory_mb(1) * attempt,
        runtime=lambda wc, attempt: farm_minutes("validate", wc.farm, 1) * attempt,
    shell:
        "export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1;"
        " {params.cli} -q validate {input.farm:q} {input.schedule:q} {input.plan:q}"
        " --junit {output:q} 2> {log:q}"

# The study: base missions x fleet sizes x separations Γ_dis x deadlines (x margins ζ x
# standoffs x scan speeds when swept), every plan flown in Monte-Carlo simulations (wind
# levels x seeds) and, when configured, in a margin study on rotorpy; one CSV and the
# figures at the end.
#
# One case = one folder OUT/<mission>/h<T>/d<N>_s<Γ>[_z<ζ>][_o<standoff>][_v<speed>]/
# holding mission.yaml (make_case.py) and, per CLI stage (targets -> allocate -> refine ->
# report), its artefact, a <stage>.status file (run_stage.sh: "stage exit-code seconds")
# and <stage>.log (the CLI's stderr). Exit 3 (infeasible) and 4 (unsatisfied) are results:
# the status records them, an infeasible stage's artefact is an empty file and the stages
# after it are recorded as skipped. Exit 1 or 2 fails the job and, with keep-going
# (profiles/default), only what depends on it.
#
# Re-runs: every rule's inputs are the files it reads (base mission, scripts, upstream
# artefacts) and its params the settings it uses (CLI options per stage, home layout,
# axes, wind), so Snakemake re-runs a job when one of them changed, and what follows.

wildcard_constraints:
    case=r"[A-Za-z0-9][A-Za-z0-9_-]*/h[0-9.e+]+/d\d+_s[0-9.e+-]+(_[zov][0-9.e+-]+)*",
    group="|".join(re.escape(g) for g in GROUPS) or "(?!)",
    wind=r"[A-Za-z0-9][A-Za-z0-9-]*",
    seed=r"\d+",


rule mission:
    conda:
        ENV
    input:
        base=lambda wc: str(case_of(wc).mission.base),
        script=SCRIPTS / "make_case.py",
    output:
        f"{CASE}/mission.yaml",
    params:
        python=PYTHON,
        drones=lambda wc: case_of(wc).drones,
        separation=lambda wc: case_of(wc).separation_m,
        horizon=lambda wc: case_of(wc).horizon_s,
        spacing=lambda wc: case_of(wc).mission.home_spacing_m,
        home_y=lambda wc: case_of(wc).mission.home_y_m,
        home_z=lambda wc: case_of(wc).mission.home_z_m,
        margin=lambda wc: case_of(wc).mission.workspace_margin_m,
        axes=lambda wc: shlex.join(case_of(wc).case_options()),
    log:
        f"{CASE}/mission.log",
    shell:
        "{params.python:q} {input.script:q} {input.base:q} {output:q} --drones {params.drones}"
        " --separation {params.separation} --horizon {params.horizon}"
        " --home-spacing {params.spacing} --home-y {params.home_y} --home-z {params.home_z}"
        " --workspace-margin {params.margin} {params.axes} 2> {log:q}"


rule targets:
    conda:
        ENV
    input:
        mission=f"{CASE}/mission.yaml",
        stage=SCRIPTS / "run_stage.sh",
    output:
        artefact=f"{CASE}/targets.json",
        status=f"{CASE}/targets.status",
    log:
        f"{CASE}/targets.log",
    threads: 1
    resources:
        **res("targets"),
    params:
        cli=CLI,
        stage=STAGE,
    shell:
        "export OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads} MKL_NUM_THREADS={threads};"
        " {params.stage} {params.cli} targets {input.mission:q} {output.artefact:q}"
        " {output.status:q} -"


rule allocate:
    conda:
        ENV
    input:
        artefact=f"{CASE}/targets.json",
        up=f"{CASE}/targets.status",
        stage=SCRIPTS / "run_stage.sh",
    output:
        artefact=f"{CASE}/allocation.json",
        status=f"{CASE}/allocate.status",
    log:
        f"{CASE}/allocate.log",
    params:
        cli=CLI,
        stage=STAGE,
        opts=options("allocate"),
    threads: 1
    resources:
        **res("allocate"),
    shell:
        "export OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads} MKL_NUM_THREADS={threads};"
        " {params.stage} {params.cli} allocate {input.artefact:q} {output.artefact:q}"
        " {output.status:q} {input.up:q} {params.opts}"


rule refine:
    conda:
        ENV
    input:
        artefact=f"{CASE}/allocation.json",
        up=f"{CASE}/allocate.status",
        stage=SCRIPTS / "run_stage.sh",
    output:
        artefact=f"{CASE}/plan.json",
        status=f"{CASE}/refine.status",
    log:
        f"{CASE}/refine.log",
    params:
        cli=CLI,
        stage=STAGE,
        opts=options("refine"),
    threads: 1
    resources:
        **res("refine"),
    shell:
        "export OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads} MKL_NUM_THREADS={threads};"
        " {params.stage} {params.cli} refine {input.artefact:q} {output.artefact:q}"
        " {output.status:q} {input.up:q} {params.opts}"


rule report:
    conda:
        ENV
    input:
        artefact=f"{CASE}/plan.json",
        up=f"{CASE}/refine.status",
        stage=SCRIPTS / "run_stage.sh",
    output:
        artefact=f"{CASE}/report.json",
        status=f"{CASE}/report.status",
    log:
        f"{CASE}/report.log",
    params:
        cli=CLI,
        stage=STAGE,
        opts=options("report"),
    threads: 1
    resources:
        **res("report"),
    shell:
        "export OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads} MKL_NUM_THREADS={threads};"
        " {params.stage} {params.cli} report {input.artefact:q} {output.artefact:q}"
        " {output.status:q} {input.up:q} {params.opts}"


rule scenario:
    conda:
        ENV
    input:
        script=SCRIPTS / "make_scenario.py",
    output:
        f"{OUT}/scenarios/{{wind}}.yaml",
    params:
        python=PYTHON,
        args=lambda wc: shlex.join(next(w for w in STUDY.winds if w.name == wc.wind).script_args()),
    log:
        f"{OUT}/scenarios/{{wind}}.log",
    shell:
        "{params.python:q} {input.script:q} {output:q} --name {wildcards.wind} {params.args} 2> {log:q}"


rule simulate:
    conda:
        ENV
    input:
        plan=f"{CASE}/plan.json",
        up=f"{CASE}/refine.status",
        scenario=f"{OUT}/scenarios/{{wind}}.yaml",
        stage=SCRIPTS / "run_stage.sh",
    output:
        artefact=f"{CASE}/flights/{{wind}}_seed{{seed}}.json",
        status=f"{CASE}/flights/{{wind}}_seed{{seed}}.status",
    log:
        f"{CASE}/flights/{{wind}}_seed{{seed}}.log",
    params:
        cli=CLI,
        stage=STAGE,
        opts=options("simulate"),
    threads: 1
    resources:
        **res("simulate"),
    shell:
        "export OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads} MKL_NUM_THREADS={threads};"
        " {params.stage} {params.cli} simulate {input.plan:q} {output.artefact:q}"
        " {output.status:q} {input.up:q} --events {input.scenario:q} --seed {wildcards.seed}"
        " {params.opts}"


rule margin:
    conda:
        ENV
    input:
        plan=f"{CASE}/plan.json",
        up=f"{CASE}/refine.status",
        stage=SCRIPTS / "run_stage.sh",
    output:
        artefact=f"{CASE}/margin.json",
        status=f"{CASE}/margin.status",
    log:
        f"{CASE}/margin.log",
    params:
        cli=CLI,
        stage=STAGE,
        study=shlex.join(STUDY.margin.cli_args()) if STUDY.margin else "",
        opts=options("margin"),
    threads: 1
    resources:
        **res("margin"),
    shell:
        "export OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads} MKL_NUM_THREADS={threads};"
        " {params.stage} {params.cli} margin {input.plan:q} {output.artefact:q}"
        " {output.status:q} {input.up:q} {params.study} {params.opts}"


rule collect:
    conda:
        ENV
    input:
        reports=[f"{OUT}/{c.path}/report.status" for c in STUDY.cases],
        flights=FLIGHTS,
        margins=MARGINS,
        script=SCRIPTS / "collect.py",
    output:
        f"{OUT}/results.csv",
    params:
        out=lambda wc, output: str(Path(output[0]).parent),
        python=PYTHON,
        cases=[f"{OUT}/{c.path}" for c in STUDY.cases],
    log:
        f"{OUT}/collect.log",
    shell:
        "{params.python:q} {input.script:q} csv {output:q} --root {params.out:q} --cases {params.cases:q}"
        " --flights {input.flights:q} 2> {log:q}"


rule figure:
    conda:
        ENV
    input:
        csv=f"{OUT}/results.csv",
        script=SCRIPTS / "collect.py",
    output:
        f"{OUT}/figures/{{group}}.png",
    params:
        python=PYTHON,
        cases=lambda wc: [c.path for c in GROUPS[wc.group]],
    log:
        f"{OUT}/figures/{{group}}.log",
    shell:
        "{params.python:q} {input.script:q} figure {input.csv:q} {output:q}"
        " --cases {params.cases:q} 2> {log:q}"


rule flight_figure:
    conda:
        ENV
    input:
        csv=f"{OUT}/results.csv",
        script=SCRIPTS / "collect.py",
    output:
        f"{OUT}/figures/{{group}}_flights.png",
    params:
        python=PYTHON,
        cases=lambda wc: [c.path for c in GROUPS[wc.group]],
    log:
        f"{OUT}/figures/{{group}}_flights.log",
    shell:
        "{params.python:q} {input.script:q} flights {input.csv:q} {output:q}"
        " --cases {params.cases:q} 2> {log:q}"

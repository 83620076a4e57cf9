# Stage 3: the semantic parametric map per city or per sequence (mapping.scope; architecture section 1,
# steps 3-4), its quality against the truth, the paper's Table 1 and the reprojection of the map
# into the camera.


if config["mapping"]["scope"] == "city":

    rule fit_city_map:
        input:
            unpack(lambda wildcards: targets.city_map_inputs(config, wildcards.mapcity)),
        output:
            map="results/maps/{mapcity}/map.parquet",
            rejected="results/maps/{mapcity}/map_rejected.parquet",
            ply="results/maps/{mapcity}/map.ply",
        log:
            "results/logs/fit_city_map/{mapcity}.log",
        benchmark:
            "results/benchmarks/fit_city_map/{mapcity}.tsv"
        conda:
            ENV
        threads: config["mapping"]["threads"]
        resources:
            mem_mb=mem_mb_of("fit_city_map"),
            runtime=runtime_of("fit_city_map"),
        params:
            mapping=targets.mapping_params(config),
            sequences=lambda wildcards: targets.map_sequences(config, wildcards.mapcity),
        script:
            "../scripts/fit_city_map.py"

    rule sequence_map:
        input:
            map=lambda wildcards: f"results/maps/{city_name_of(wildcards)}/map.parquet",
        output:
            map="results/{seq}/map.parquet",
        log:
            "results/logs/sequence_map/{seq}.log",
        benchmark:
            "results/benchmarks/sequence_map/{seq}.tsv"
        conda:
            ENV
        resources:
            mem_mb=mem_mb_of("sequence_map"),
            runtime=runtime_of("sequence_map"),
        params:
            city=city_name_of,
            fusion=config["mapping"]["city"],
        script:
            "../scripts/sequence_map.py"

else:

    rule fit_map:
        input:
            drive="results/drives/{seq}",
            detections="results/{seq}/detections.parquet",
            poses="results/{seq}/poses.parquet",
        output:
            map="results/{seq}/map.parquet",
            rejected="results/{seq}/map_rejected.parquet",
            ply="results/{seq}/map.ply",
        log:
            "results/logs/fit_map/{seq}.log",
        benchmark:
            "results/benchmarks/fit_map/{seq}.tsv"
        conda:
            ENV
        threads: config["mapping"]["threads"]
        resources:
            mem_mb=mem_mb_of("fit_map"),
            runtime=runtime_of("fit_map"),
        params:
            mapping=targets.mapping_params(config),
        script:
            "../scripts/fit_map.py"


rule map_quality:
    input:
        drive="results/drives/{seq}",
        map="results/{seq}/map.parquet",
        detections="results/{seq}/detections.parquet",
        poses="results/{seq}/poses.parquet",
    output:
        counts="results/{seq}/map_quality_counts.parquet",
        errors="results/{seq}/map_quality_errors.parquet",
    log:
        "results/logs/map_quality/{seq}.log",
    benchmark:
        "results/benchmarks/map_quality/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("map_quality"),
        runtime=runtime_of("map_quality"),
    params:
        evaluation=config["evaluation"],
    script:
        "../scripts/map_quality.py"


rule map_table:
    input:
        counts=expand("results/{seq}/map_quality_counts.parquet", seq=SCORED),
        errors=expand("results/{seq}/map_quality_errors.parquet", seq=SCORED),
    output:
        csv=report(
            "results/tables/map_quality.csv",
            caption="../report/map_quality.rst",
            category="Map",
        ),
        md="results/tables/map_quality.md",
    log:
        "results/logs/map_table.log",
    benchmark:
        "results/benchmarks/map_table.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("map_table"),
        runtime=runtime_of("map_table"),
    script:
        "../scripts/map_table.py"


rule look_alike_roc:
    input:
        unpack(lambda wildcards: targets.look_alike_inputs(config)),
    output:
        csv="results/tables/look_alike_roc.csv",
        md="results/tables/look_alike_roc.md",
        curves="results/tables/look_alike_roc_curves.csv",
        curves_md="results/tables/look_alike_roc_curves.md",
        png=report(
            "results/figures/look_alike_roc.png",
            caption="../report/look_alike_roc.rst",
            category="Map",
        ),
    log:
        "results/logs/look_alike_roc.log",
    benchmark:
        "results/benchmarks/look_alike_roc.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("look_alike_roc"),
        runtime=runtime_of("look_alike_roc"),
    params:
        sequences=targets.simulated_sequences(config),
        map_of=targets.look_alike_map_of(config),
        scope=config["mapping"]["scope"],
        mapping=config["mapping"],
    script:
        "../scripts/look_alike_roc.py"


rule table1:
    input:
        poses=expand("results/{seq}/poses.parquet", seq=config["sequences"]),
        maps=expand("results/{seq}/map.parquet", seq=config["sequences"]),
        splits=expand("results/{seq}/split.parquet", seq=config["sequences"]),
    output:
        csv=report(
            "results/tables/table1.csv",
            caption="../report/table1.rst",
            category="Tables",
        ),
        md="results/tables/table1.md",
        tex="results/tables/table1.tex",
    log:
        "results/logs/table1.log",
    benchmark:
        "results/benchmarks/table1.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("table1"),
        runtime=runtime_of("table1"),
    script:
        "../scripts/table1.py"


rule reproject:
    input:
        drive="results/drives/{seq}",
        map="results/{seq}/map.parquet",
        detections="results/{seq}/detections.parquet",
        poses="results/{seq}/poses.parquet",
        errors="results/{seq}/map_quality_errors.parquet",
    output:
        scores="results/{seq}/reprojection.parquet",
        figure=report(
            "results/figures/reprojection_{seq}.png",
            caption="../report/reprojection.rst",
            category="Map",
        ),
    log:
        "results/logs/reproject/{seq}.log",
    benchmark:
        "results/benchmarks/reproject/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("reproject"),
        runtime=runtime_of("reproject"),
    params:
        evaluation=config["evaluation"],
    script:
        "../scripts/reproject.py"


rule reprojection_table:
    input:
        scores=expand(
            "results/{seq}/reprojection.parquet",
            seq=targets.simulated_sequences(config),
        ),
    output:
        csv=report(
            "results/tables/reprojection.csv",
            caption="../report/reprojection.rst",
            category="Map",
        ),
        md="results/tables/reprojection.md",
    log:
        "results/logs/reprojection_table.log",
    benchmark:
        "results/benchmarks/reprojection_table.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("reprojection_table"),
        runtime=runtime_of("reprojection_table"),
    script:
        "../scripts/reprojection_table.py"

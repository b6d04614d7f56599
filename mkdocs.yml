site_name: bench-dragon
site_description: >-
  The bench dragon of the modelling contest as CasADi/Ipopt NLPs, every number checked by an
  independent numpy method.
docs_dir: docs
# Pages as 02-termination.html, not 02-termination/index.html: the built site then works when
# opened straight from disk (file://), as in a classroom without a server or a network.
use_directory_urls: false

theme:
  name: material
  # No Google Fonts: the site must read without a network (system fonts instead).
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      toggle:
        icon: material/weather-night
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/weather-sunny
        name: Light mode

markdown_extensions:
  - tables
  - admonition
  - attr_list
  - def_list
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

extra_javascript:
  - javascripts/mathjax.js
  # Vendored by `python -m experiments.vendor_docs_assets` (with its fonts and TeX extensions),
  # so formulas render with no network.
  - assets/mathjax/tex-mml-chtml.js

nav:
  - Home: index.md
  - Start here: start-here.md
  - Chapters:
      - 1. Coiling in: 01-coiling-in.md
      - 2. When coiling must stop: 02-termination.md
      - 3. The smallest pitch: 03-min-pitch.md
      - 4. Turning around: 04-turnaround.md
      - 5. The speed limit: 05-speed-limit.md
      - 6. Designing the turnaround: 06-designing-the-turnaround.md
  - Your own variant: your-own-variant.md
  - Studies: studies.md
  - The result files (JSON schema): json-schema.md
  - How the formulation is built: architecture.md
  - Where the background paper goes wrong: paper-errors.md

# Broken links and anchors fail `mkdocs build --strict`; a page missing from the nav does not
# (it is still built), so a new chapter can land before its nav entry.
validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

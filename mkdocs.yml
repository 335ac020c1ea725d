site_name: torcharc
site_description: Arc-length reparametrisation of parametric curves in PyTorch.
docs_dir: docs
site_dir: site
# Pages as page.html, links to files: the site opened from disk (file://) navigates, where
# folder URLs (page/) would show a folder listing instead of page/index.html.
use_directory_urls: false
strict: true
# Python files beside the pages (the figure script, the build hook) are not part of the site.
exclude_docs: |
  *.py
hooks:
  - docs/hooks/mathjax.py
  - docs/hooks/bases.py

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Coming from three.js or Godot: coming-from-other-libraries.md
  - Conventions (shapes & symbols): conventions.md
  - How it works (arc length): how-it-works.md
  - Motion and animation: motion.md
  - Text and drawings: text-and-drawings.md
  - Learning with torcharc: learning.md
  - Performance: performance.md
  - ODE against table: comparison.md
  - API reference:
      - api/index.md
      - Curves: api/curves.md
      - Arc length: api/arc-length.md
      - Inversion: api/inversion.md
      - Reparametrisation: api/reparametrisation.md
      - Motion: api/motion.md
      - Files (SVG, fonts, glTF): api/io.md
      - Geometry: api/geometry.md
      - Diagnostics: api/diagnostics.md
      - Losses: api/losses.md
      - Methods: api/methods.md

theme:
  name: material
  # System fonts: the site loads nothing from the network.
  font: false
  features:
    - content.code.copy
    - navigation.sections
    - toc.follow
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: Light mode

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              # Shapes and kinds are written in the docstrings' prose; `a, b, c:` entries
              # document several parameters at once.
              warn_missing_types: false
              warn_unknown_params: false
            # One item per entry, "name (type, default) – description": an entry naming several
            # parameters reads as it is written (a table would give it one type and default).
            docstring_section_style: list
            members_order: source
            show_root_heading: true
            show_root_toc_entry: false
            show_source: false
            show_bases: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            heading_level: 2
            filters: ["!^_[^_]", "^_derivatives$"]

# Maths is rendered in the browser by MathJax, which the build copies into the site from a
# Python package (docs/hooks/mathjax.py): the site needs no network to build or to read.
extra_javascript:
  - javascripts/mathjax.js
  - assets/mathjax/tex-chtml.js

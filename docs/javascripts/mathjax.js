// MathJax settings for the maths that pymdownx.arithmatex marks (class "arithmatex").
// Loaded before assets/mathjax/tex-chtml.js, which the site ships (no network needed).
window.MathJax = {
  tex: {
    inline: [["\\(", "\\)"]],
    display: [["\\[", "\\]"]],
    processEscapes: true,
    processEnvironments: true,
  },
  options: {
    ignoreHtmlClass: ".*|",
    // the pages' maths, and the maths in headings as the tables of contents show them
    processHtmlClass: "arithmatex|md-ellipsis",
  },
};

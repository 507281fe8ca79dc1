// Shared by the report's files: the data (data.json, or sys.inputs.data from the build) and the
// helpers that format it. Every run-dependent number comes from the data; prose is ours.
#let data = if "data" in sys.inputs { json(bytes(sys.inputs.data)) } else { json("data.json") }
#let p1 = data.p1
#let p2 = data.p2
#let md(s) = eval(s, mode: "markup")
#let paras(list) = for s in list [#md(s) #parbreak()]


// A data table: header row in bold, small type; columns share the page width, long cells wrap.
#let tbl(t, size: 7pt, cols: none) = {
  set text(size: size)
  set par(justify: false)
  let n = t.header.len()
  table(
    columns: if cols == none { (auto,) * n } else { cols },
    inset: (x: 3pt, y: 2pt),
    stroke: 0.4pt + luma(160),
    align: left,
    table.header(..t.header.map(h => strong(h))),
    // let long names (run_names, a/b paths) break after _ and /
    ..t.rows.flatten().map(c => c.replace("_", "_\u{200B}").replace("/", "/\u{200B}")),
  )
}
#let fig(f, caption, width: 100%) = figure(
  if f.file != none { image(f.file, width: width) } else { text(style: "italic")[(#f.missing)] },
  caption: caption,
)
#let none-yet(t, what) = if t.rows.len() == 0 { emph(what) } else { tbl(t) }

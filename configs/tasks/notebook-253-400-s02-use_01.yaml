# Notebook-147: component-ablation clip (paper, appendix "Component Ablation": reference frames [253, 400))
name: notebook-253-400-s02-use_01
label: Notebook-147
group: ablation
object: notebook
sequence: s02/notebook_use_01
start: 253
end: 400
motion_speed: 1.0

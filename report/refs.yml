mnih:
  type: article
  title: Human-level control through deep reinforcement learning
  author: ["Mnih, Volodymyr", "Kavukcuoglu, Koray", "Silver, David", "Rusu, Andrei A.", "Veness, Joel", "Bellemare, Marc G.", "Graves, Alex"]
  date: 2015
  parent:
    type: periodical
    title: Nature
    volume: 518
  page-range: 529-533
vanhasselt:
  type: article
  title: Deep reinforcement learning with double Q-learning
  author: ["van Hasselt, Hado", "Guez, Arthur", "Silver, David"]
  date: 2016
  parent:
    type: proceedings
    title: Proceedings of the AAAI Conference on Artificial Intelligence
wang:
  type: article
  title: Dueling network architectures for deep reinforcement learning
  author: ["Wang, Ziyu", "Schaul, Tom", "Hessel, Matteo", "van Hasselt, Hado", "Lanctot, Marc", "de Freitas, Nando"]
  date: 2016
  parent:
    type: proceedings
    title: International Conference on Machine Learning (ICML)
watkins:
  type: article
  title: Q-learning
  author: ["Watkins, Christopher J. C. H.", "Dayan, Peter"]
  date: 1992
  parent:
    type: periodical
    title: Machine Learning
    volume: 8
  page-range: 279-292
hasselt:
  type: article
  title: Double Q-learning
  author: ["van Hasselt, Hado"]
  date: 2010
  parent:
    type: proceedings
    title: Advances in Neural Information Processing Systems 23
agarwal:
  type: article
  title: Deep reinforcement learning at the edge of the statistical precipice
  author: ["Agarwal, Rishabh", "Schwarzer, Max", "Castro, Pablo Samuel", "Courville, Aaron", "Bellemare, Marc G."]
  date: 2021
  parent:
    type: proceedings
    title: Advances in Neural Information Processing Systems 34
efron:
  type: book
  title: An Introduction to the Bootstrap
  author: ["Efron, Bradley", "Tibshirani, Robert J."]
  date: 1993
  publisher: Chapman & Hall
wilson:
  type: article
  title: Probable inference, the law of succession, and statistical inference
  author: ["Wilson, Edwin B."]
  date: 1927
  parent:
    type: periodical
    title: Journal of the American Statistical Association
    volume: 22
  page-range: 209-212
gymnasium:
  type: article
  title: "Gymnasium: a standard interface for reinforcement learning environments"
  author: ["Towers, Mark", "Kwiatkowski, Ariel", "Terry, Jordan", "Balis, John U.", "De Cola, Gianluca", "Deleu, Tristan", "Goulão, Manuel"]
  date: 2024
  serial-number:
    arxiv: "2407.17032"
